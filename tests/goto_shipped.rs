//! The shipped PointGoal policy (`models/pointgoal/`, trained by `tools/vmsr_train/hrl.py`)
//! run by the runtime reaches goals in the `test` building at the rate it reached in training:
//! the same 200 evaluation episodes the trainer scored (its `training.json`), driven by tract
//! and the Rust executor instead of PyTorch. Only the sampling RNG differs, so the trainer's
//! success rate must lie inside the runtime's 95 % interval.

use std::path::Path;
use std::sync::Arc;
use vmsr_runtime::config::ActionMode;
use vmsr_runtime::executor::{GoalAgent, GoalSettings};
use vmsr_sim::eval::goto::{run_pointgoal, summarise, GotoEvalSettings};
use vmsr_sim::splits;

#[test]
fn shipped_pointgoal_policy_reaches_goals_at_its_training_success_rate() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/pointgoal");
    let training: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("training.json")).unwrap()).unwrap();
    let trained = &training["final"];
    let (episodes, seed) = (
        trained["episodes"].as_u64().unwrap() as usize,
        trained["seed"].as_u64().unwrap(),
    );
    let envs = training["args"]["envs"].as_u64().unwrap() as usize;
    assert_eq!(training["args"]["building"], "test");
    assert_eq!(training["args"]["option_length"], 5);

    let settings = GoalSettings {
        action: ActionMode::Sample,
        seed,
    };
    let agent = GoalAgent::load(&dir, settings).unwrap();
    assert_eq!(agent.subroutine_length(), 5, "L comes from meta.onnx");
    let (mut policy, mut rng) = agent.into_parts();
    let building = Arc::new(splits::building("test").unwrap());
    let run = GotoEvalSettings {
        episodes,
        envs: envs.min(episodes),
        seed,
        budget: None,
    };
    let finished = run_pointgoal(&mut policy, &mut rng, building, &run).unwrap();
    assert_eq!(finished.len(), episodes);
    let summary = summarise(&finished, seed);
    let python = trained["success"].as_f64().unwrap();
    let rust = summary.success_rate;
    assert!(
        rust.lo <= python && python <= rust.hi,
        "trainer {python:.3} outside the runtime's {:.3} [{:.3}, {:.3}]",
        rust.mean,
        rust.lo,
        rust.hi
    );
    // and it is a policy that does the task, not one that wanders: random actions reach
    // under 1 % of these goals (tests/tasks_goal.rs)
    assert!(rust.mean > 0.2, "success {:.3}", rust.mean);
}
