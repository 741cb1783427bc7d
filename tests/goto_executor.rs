//! The goal executor on the tiny fixtures (μ: K = 4, L = 3, PointGoal; π: Hd = 32, T = 3):
//! z is drawn by μ every L steps (L from μ, not π) with h reset, μ sees the goal, a seed fixes
//! the run, argmax mode takes the argmaxes, and the control loop drives it to a goal.

use prost::Message;
use std::path::{Path, PathBuf};
use tract_onnx::pb::ModelProto;
use vmsr_runtime::config::ActionMode;
use vmsr_runtime::executor::{AgentError, Decision, MAX_HIDDEN};
use vmsr_runtime::executor::{GoalAgent, GoalSettings};
use vmsr_runtime::nets::{Meta, Subroutine};

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny")
}

fn settings(action: ActionMode, seed: u64) -> GoalSettings {
    GoalSettings { action, seed }
}

fn policy(action: ActionMode, seed: u64) -> GoalAgent {
    GoalAgent::load(&fixture_dir(), settings(action, seed)).unwrap()
}

/// μ from the fixture with `vmsr.subroutine_length` set to `l`.
fn meta_with_l(l: usize) -> Meta {
    let path = fixture_dir().join("meta.onnx");
    let mut proto = ModelProto::decode(&std::fs::read(&path).unwrap()[..]).unwrap();
    for p in proto.metadata_props.iter_mut() {
        if p.key == "vmsr.subroutine_length" {
            p.value = l.to_string();
        }
    }
    Meta::from_bytes(&proto.encode_to_vec(), &path, 1).unwrap()
}

fn pi() -> Subroutine {
    Subroutine::load(&fixture_dir().join("subroutine.onnx"), 1, MAX_HIDDEN).unwrap()
}

/// Steps on a frame that changes every step and a goal that comes closer.
fn run(p: &mut GoalAgent, steps: usize) -> Vec<Decision> {
    (0..steps)
        .map(|i| {
            for (j, v) in p.frame_mut().unwrap().iter_mut().enumerate() {
                *v = (((i * 31 + j * 7) % 97) as f32 / 97.0) * 2.0 - 1.0;
            }
            p.set_goal([5.0 - 0.1 * i as f32, 0.3 * i as f32 - 1.0]);
            p.step().unwrap()
        })
        .collect()
}

#[test]
fn z_is_drawn_every_l_steps_of_mu_not_pi_and_h_is_reset() {
    for l in [3usize, 5] {
        let mut p = GoalAgent::new(meta_with_l(l), pi(), settings(ActionMode::Sample, 2)).unwrap();
        assert_eq!(p.subroutine_length(), l);
        for step in 0..4 * l {
            let d = run(&mut p, 1)[0];
            let start = step % l == 0;
            assert_eq!(d.new_subroutine, start, "L {l} step {step}");
            assert_eq!(
                p.chooser_probs().is_some(),
                start,
                "μ runs only at option starts"
            );
            if let Some(probs) = p.chooser_probs() {
                assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            }
            let h_seen = p.ring().get(1).unwrap();
            assert_eq!(
                h_seen.iter().all(|v| *v == 0.0),
                start,
                "L {l} step {step}: h is zero exactly at option starts"
            );
            assert_eq!(p.episode().steps_in_subroutine(), (step + 1) % l);
            assert_eq!(p.episode().prev_action(), d.action);
        }
    }
}

#[test]
fn z_stays_fixed_within_an_option_and_argmax_takes_the_argmaxes() {
    let mut p = policy(ActionMode::Argmax, 0);
    let ds = run(&mut p, 12);
    for chunk in ds.chunks(3) {
        assert!(chunk.iter().all(|d| d.z == chunk[0].z));
    }
    for d in &ds {
        assert_eq!(
            d.action.index(),
            vmsr_runtime::executor::argmax(&d.action_probs)
        );
    }
    // At an option start, argmax z is μ's most likely subroutine.
    let mut p = policy(ActionMode::Argmax, 0);
    let d = run(&mut p, 1)[0];
    assert_eq!(
        d.z,
        vmsr_runtime::executor::argmax(p.chooser_probs().unwrap())
    );
}

#[test]
fn the_same_seed_gives_the_same_run_and_another_seed_another() {
    let go = |seed| {
        let mut p = policy(ActionMode::Sample, seed);
        run(&mut p, 30)
    };
    let (a, b, c) = (go(42), go(42), go(43));
    assert_eq!(a, b);
    let picks = |ds: &[Decision]| ds.iter().map(|d| (d.z, d.action)).collect::<Vec<_>>();
    assert_ne!(picks(&a), picks(&c));
}

#[test]
fn the_goal_reaches_mu() {
    // Same frame, same seed, two goals: μ's softmax differs, so the goal path is live.
    let probs = |goal: [f32; 2]| {
        let mut p = policy(ActionMode::Sample, 1);
        p.frame_mut().unwrap().fill(0.1);
        p.set_goal(goal);
        p.step().unwrap();
        p.chooser_probs().unwrap().to_vec()
    };
    let near = probs([0.5, 0.0]);
    assert_ne!(near, probs([6.0, 2.5]));
    assert_eq!(near, probs([0.5, 0.0]));
}

#[test]
fn an_episode_reset_restarts_the_option_and_prev_action() {
    let mut agent = GoalAgent::load(&fixture_dir(), settings(ActionMode::Sample, 4)).unwrap();
    agent.frame_mut().unwrap().fill(0.3);
    agent.set_goal([2.0, 0.1]);
    assert!(agent.step().unwrap().new_subroutine);
    assert!(!agent.step().unwrap().new_subroutine);
    agent.reset();
    assert_eq!(agent.episode().steps_in_subroutine(), 0);
    assert_eq!(agent.episode().prev_action(), vmsr_runtime::Action::Stay);
    assert!(agent.ring().is_empty());
    assert!(agent.step().unwrap().new_subroutine);
}

#[test]
fn the_executor_runs_one_robot() {
    let meta = Meta::load(&fixture_dir().join("meta.onnx"), 2).unwrap();
    let e = GoalAgent::new(meta, pi(), settings(ActionMode::Sample, 0))
        .err()
        .unwrap();
    assert!(matches!(e, AgentError::Batch(2)), "{e}");
}

mod in_the_loop {
    use super::*;
    use std::sync::Arc;
    use vmsr_runtime::config::RobotConfig;
    use vmsr_runtime::control::{ControlLoop, LoopError, PointGoal, RunLog};
    use vmsr_runtime::Pose;
    use vmsr_sim::camera::SimCamera;
    use vmsr_sim::render::{CameraModel, Renderer};
    use vmsr_sim::{Building, SimRobot};

    fn rig(start: Pose) -> ControlLoop<SimCamera, SimRobot> {
        let room = Arc::new(Building::walled_room("room", 6.0, 4.0));
        let robot_config = RobotConfig {
            radius_m: 0.18,
            step_m: 0.4,
            turn_deg: 30.0,
            noise: 0.0,
        };
        let robot = SimRobot::new(Arc::clone(&room), &robot_config, start, 0);
        let camera = CameraModel {
            height_m: 1.2,
            pitch_deg: -15.0,
            hfov_deg: 60.0,
            width: 32,
            height: 24,
        };
        let camera = SimCamera::new(Renderer::new(room, camera).unwrap(), robot.pose_handle());
        let agent = GoalAgent::load(&fixture_dir(), settings(ActionMode::Sample, 0)).unwrap();
        ControlLoop::new(camera, robot, &agent, (32, 24), 1.0)
    }

    #[test]
    fn the_loop_feeds_the_goal_from_the_pose_and_stops_on_budget_or_success() {
        let start = Pose::new(3.0, 2.0, 0.0);
        let mut control = rig(start);
        let mut agent = GoalAgent::load(&fixture_dir(), settings(ActionMode::Sample, 9)).unwrap();
        let goal = PointGoal::relative_to(&start, 2.0, 1.0, 0.4, 8);
        let mut log = RunLog::new(Vec::new());
        let report = control.run_to_goal(&mut agent, &goal, &mut log).unwrap();
        let entries =
            vmsr_runtime::control::run_log::parse(&String::from_utf8(log.into_inner()).unwrap())
                .unwrap();
        assert_eq!(entries.len() as u32, report.episode.steps);
        assert_eq!(report.episode.poses.len() as u32, report.episode.steps + 1);
        for (e, before) in entries.iter().zip(&report.episode.poses) {
            assert_eq!(
                e.goal,
                Some(goal.vector(before)),
                "μ sees the goal from the pose"
            );
        }
        let last = report.episode.poses.last().unwrap();
        assert!((report.final_distance_m - goal.distance(last)).abs() < 1e-6);
        assert_eq!(report.success, report.final_distance_m <= 0.4);
        assert!(report.success || report.episode.steps == 8, "{report:?}");
        // Already there: success without a step.
        let here = PointGoal::relative_to(&start, 0.1, 0.0, 0.4, 8);
        let mut control = rig(start);
        let r = control
            .run_to_goal(&mut agent, &here, &mut RunLog::new(std::io::sink()))
            .unwrap();
        assert!(r.success && r.episode.steps == 0);
    }

    #[test]
    fn a_base_without_a_pose_estimate_is_an_error() {
        let control = rig(Pose::new(3.0, 2.0, 0.0));
        let (camera, _) = control.into_parts();
        let mut agent = GoalAgent::load(&fixture_dir(), settings(ActionMode::Sample, 0)).unwrap();
        let blind = vmsr_runtime::mock::MockBase::obedient().with_pose(None);
        let mut control = ControlLoop::new(camera, blind, &agent, (32, 24), 1.0);
        let goal = PointGoal {
            x: 1.0,
            y: 1.0,
            radius_m: 0.4,
            budget: 5,
        };
        let e = control
            .run_to_goal(&mut agent, &goal, &mut RunLog::new(std::io::sink()))
            .unwrap_err();
        assert!(matches!(e, LoopError::NoPose), "{e}");
    }
}
