//! The subroutine executor on the tiny fixture models (K = 4, Hd = 32, T = 3): z is drawn every
//! T steps with h reset, the modes (affordance / uniform / fixed z, sample / argmax) behave, and
//! a seed fixes the run.

use std::path::{Path, PathBuf};
use vmsr_runtime::config::{ActionMode, PrevAction, ZMode};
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
    ExploreAgent::new(
        aff,
        sub,
        AgentSettings {
            z,
            action,
            prev_action: PrevAction::Chosen,
            seed,
        },
    )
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

/// The frame of row `b` at step `i`, as `run` writes it for one agent.
fn pattern(i: usize, b: usize, len: usize) -> impl Iterator<Item = f32> {
    (0..len).map(move |j| ((((i + 7 * b) * 31 + j * 7) % 97) as f32 / 97.0) * 2.0 - 1.0)
}

#[test]
fn a_batch_of_episodes_is_each_row_run_alone() {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use vmsr_runtime::executor::{EpisodeState, Executor, ExploreChooser, ZRule};
    let dir = fixture_dir();
    let (batch, steps) = (3, 12);
    let aff = Affordance::load(&dir.join("affordance.onnx"), batch).unwrap();
    let sub = Subroutine::load(&dir.join("subroutine.onnx"), batch, 512).unwrap();
    let chooser = ExploreChooser::new(aff, ZRule::Affordance).unwrap();
    let mut exec = Executor::new(sub, chooser, ActionMode::Sample).unwrap();
    let mut episodes: Vec<EpisodeState> = (0..batch).map(|_| exec.new_episode().unwrap()).collect();
    let mut rngs: Vec<ChaCha8Rng> = (0..batch as u64).map(ChaCha8Rng::seed_from_u64).collect();
    let mut decisions = vec![Decision::NONE; batch];
    let mut batched = vec![Vec::new(); batch];
    let plane = exec.frames_mut().unwrap().len() / batch;
    for i in 0..steps {
        let frames = exec.frames_mut().unwrap();
        for b in 0..batch {
            for (v, x) in frames[b * plane..(b + 1) * plane]
                .iter_mut()
                .zip(pattern(i, b, plane))
            {
                *v = x;
            }
        }
        exec.step(&mut episodes, &mut rngs, &mut decisions).unwrap();
        for b in 0..batch {
            batched[b].push(decisions[b]);
        }
    }
    for (b, rows) in batched.iter().enumerate() {
        let mut alone = agent(ZMode::Affordance, ActionMode::Sample, b as u64);
        for (i, row) in rows.iter().enumerate() {
            let frame = alone.frame_mut().unwrap();
            for (v, x) in frame.iter_mut().zip(pattern(i, b, plane)) {
                *v = x;
            }
            let d = alone.step().unwrap();
            assert_eq!(
                (d.z, d.action, d.new_subroutine),
                (row.z, row.action, row.new_subroutine),
                "row {b} step {i}"
            );
            for (p, q) in d.action_probs.iter().zip(&row.action_probs) {
                assert!((p - q).abs() < 1e-5, "row {b} step {i}: {p} vs {q}");
            }
        }
    }
    // A step must name one RNG and one decision slot per episode, within the batch.
    let e = exec
        .step(&mut episodes, &mut rngs[..2], &mut decisions)
        .unwrap_err();
    assert!(
        matches!(
            e,
            AgentError::Rows {
                rows: 3,
                rngs: 2,
                ..
            }
        ),
        "{e}"
    );
}
