//! The shipped goal policies (`models/pointgoal/`, `models/areagoal/`, trained by
//! `tools/vmsr_train/hrl.py`) run by the runtime reach their goals in the `test` building at
//! the rate they reached in training: the same 200 evaluation episodes the trainer scored (its
//! `training.json`), driven by tract and the Rust executor instead of PyTorch. Only the
//! sampling RNG differs, so the trainer's success rate must lie inside the runtime's 95 %
//! interval.

use std::path::Path;
use std::sync::Arc;
use vmsr_runtime::config::ActionMode;
use vmsr_runtime::executor::{GoalAgent, GoalSettings};
use vmsr_sim::eval::goto::{run_goal_task, summarise, GotoEvalSettings};
use vmsr_sim::splits;
use vmsr_sim::tasks::Task;
use vmsr_sim::RegionKind;

#[test]
fn shipped_pointgoal_policy_reaches_goals_at_its_training_success_rate() {
    // Random actions reach under 1 % of these goals (tests/tasks_goal.rs).
    at_training_rate("models/pointgoal", Task::PointGoal, 0.2);
}

#[test]
fn shipped_areagoal_policy_reaches_the_washrooms_at_its_training_success_rate() {
    at_training_rate("models/areagoal", Task::AreaGoal(RegionKind::Washroom), 0.1);
}

/// The policy in `folder` on `task`: the trainer's rate inside the runtime's interval, and
/// the runtime's rate above `floor` (a policy that does the task, not one that wanders).
fn at_training_rate(folder: &str, task: Task, floor: f64) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(folder);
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
    let finished = run_goal_task(&mut policy, &mut rng, building, task, &run).unwrap();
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
    assert!(rust.mean > floor, "success {:.3}", rust.mean);
}
