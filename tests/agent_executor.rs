//! The subroutine executor on the tiny fixture models (K = 4, Hd = 32, T = 3): z is drawn every
//! T steps with h reset, the modes (affordance / uniform / fixed z, sample / argmax) behave, and
//! a seed fixes the run.

use std::path::{Path, PathBuf};
use vmsr_runtime::config::{ActionMode, ZMode};
use vmsr_runtime::executor::{AgentError, AgentSettings, Decision, ExploreAgent};
use vmsr_runtime::nets::{Affordance, Subroutine};

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny")
}

fn agent_with(
    z: ZMode,
    action: ActionMode,
    seed: u64,
    batch: usize,
) -> Result<ExploreAgent, AgentError> {
    let dir = fixture_dir();
    let aff = Affordance::load(&dir.join("affordance.onnx"), batch)?;
    let sub = Subroutine::load(
        &dir.join("subroutine.onnx"),
        batch,
        vmsr_runtime::executor::MAX_HIDDEN,
    )?;
    ExploreAgent::new(aff, sub, AgentSettings { z, action, seed })
}

fn agent(z: ZMode, action: ActionMode, seed: u64) -> ExploreAgent {
    agent_with(z, action, seed, 1).unwrap()
}

/// Steps the agent on a frame that changes a little every step.
fn run(agent: &mut ExploreAgent, steps: usize) -> Vec<Decision> {
    (0..steps)
        .map(|i| {
            let frame = agent.frame_mut().unwrap();
            for (j, v) in frame.iter_mut().enumerate() {
                *v = (((i * 31 + j * 7) % 97) as f32 / 97.0) * 2.0 - 1.0;
            }
            agent.step().unwrap()
        })
        .collect()
}

#[test]
fn draws_a_new_z_every_t_steps_and_resets_h() {
    let mut a = agent(ZMode::Affordance, ActionMode::Sample, 3);
    assert_eq!(a.subroutine_length(), 3);
    for step in 0..12 {
        let d = run(&mut a, 1)[0];
        assert_eq!(d.new_subroutine, step % 3 == 0, "step {step}");
        // The h π saw this step is the ring's second-newest state.
        let h_seen = a.ring().get(1).unwrap();
        let all_zero = h_seen.iter().all(|v| *v == 0.0);
        assert_eq!(
            all_zero,
            step % 3 == 0,
            "step {step}: h reset only at subroutine starts"
        );
        // α's softmax is reported on the step it drew z, and only then.
        assert_eq!(a.affordance_probs().is_some(), step % 3 == 0, "step {step}");
        if let Some(p) = a.affordance_probs() {
            assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        assert!((d.action_probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn z_stays_fixed_within_a_subroutine() {
    let mut a = agent(ZMode::Uniform, ActionMode::Sample, 11);
    let ds = run(&mut a, 60);
    for chunk in ds.chunks(3) {
        assert!(chunk.iter().all(|d| d.z == chunk[0].z));
    }
    let mut seen = [false; 4];
    ds.iter().for_each(|d| seen[d.z] = true);
    assert_eq!(
        seen, [true; 4],
        "uniform z over 20 draws should hit all 4 subroutines"
    );
    assert!(a.affordance_probs().is_none(), "uniform z does not run α");
}

#[test]
fn fixed_z_is_used_and_checked_against_k() {
    let mut a = agent(ZMode::Fixed(2), ActionMode::Sample, 0);
    assert!(run(&mut a, 7).iter().all(|d| d.z == 2));
    let e = agent_with(ZMode::Fixed(4), ActionMode::Sample, 0, 1)
        .err()
        .unwrap();
    assert!(
        matches!(e, AgentError::FixedZOutOfRange { z: 4, k: 4 }),
        "{e}"
    );
}

#[test]
fn argmax_takes_the_most_likely_action() {
    let mut a = agent(ZMode::Affordance, ActionMode::Argmax, 0);
    for d in run(&mut a, 9) {
        let best = vmsr_runtime::executor::argmax(&d.action_probs);
        assert_eq!(d.action.index(), best);
    }
}

#[test]
fn the_same_seed_gives_the_same_decisions() {
    let a = run(&mut agent(ZMode::Affordance, ActionMode::Sample, 42), 30);
    let b = run(&mut agent(ZMode::Affordance, ActionMode::Sample, 42), 30);
    let c = run(&mut agent(ZMode::Affordance, ActionMode::Sample, 43), 30);
    assert_eq!(a, b);
    let actions = |ds: &[Decision]| ds.iter().map(|d| (d.z, d.action)).collect::<Vec<_>>();
    assert_ne!(
        actions(&a),
        actions(&c),
        "another seed should give another run"
    );
}

#[test]
fn reseeding_replays_the_run() {
    let mut a = agent(ZMode::Affordance, ActionMode::Sample, 5);
    let first = run(&mut a, 10);
    a.reseed(5);
    assert_eq!(run(&mut a, 10), first);
}

#[test]
fn the_agent_runs_one_robot() {
    let e = agent_with(ZMode::Affordance, ActionMode::Sample, 0, 2)
        .err()
        .unwrap();
    assert!(matches!(e, AgentError::Batch(2)), "{e}");
}
