//! Closed-loop runs in the simulator: the shipped models explore the test building far and
//! with far fewer collisions than a random policy, and the same seed gives the same run log.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vmsr_runtime::config::{ActionMode, Config, PrevAction, ZMode};
use vmsr_runtime::control::RunLog;
use vmsr_runtime::executor::{AgentSettings, ExploreAgent};
use vmsr_runtime::hal::Base;
use vmsr_runtime::nets::{self, Affordance, Subroutine};
use vmsr_runtime::Action;
use vmsr_sim::eval::{run_sim_episode, start_pose, ExplorationMetrics};
use vmsr_sim::{splits, Building, SimRobot};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn config() -> Config {
    Config::load(&root().join("firmware_config/sim.toml")).unwrap()
}

fn agent(models: &Path, seed: u64) -> ExploreAgent {
    let [_, aff, sub] = nets::model_paths(models);
    let settings = AgentSettings {
        z: ZMode::Affordance,
        action: ActionMode::Sample,
        prev_action: PrevAction::Chosen,
        seed,
    };
    ExploreAgent::new(
        Affordance::load(&aff, 1).unwrap(),
        Subroutine::load(&sub, 1, vmsr_runtime::executor::MAX_HIDDEN).unwrap(),
        settings,
    )
    .unwrap()
}

fn test_building() -> Arc<Building> {
    Arc::new(splits::building("test").unwrap())
}

/// The random baseline (uniform over the 4 actions) from the same start.
fn random_baseline(
    building: &Arc<Building>,
    config: &Config,
    seed: u64,
    steps: u32,
) -> ExplorationMetrics {
    let start = start_pose(building, config.robot.radius_m, seed).unwrap();
    let mut robot = SimRobot::new(Arc::clone(building), &config.robot, start, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut forwards, mut collisions) = (0, 0);
    let mut poses = vec![start];
    for _ in 0..steps {
        let action = Action::ALL[rng.random_range(0..4)];
        let outcome = robot.execute(action).unwrap();
        if action == Action::Forward {
            forwards += 1;
            collisions += outcome.is_collision() as u32;
        }
        poses.extend(robot.pose());
    }
    ExplorationMetrics::compute(&building.grid, &poses, steps, forwards, collisions, 0)
}

#[test]
fn shipped_models_explore_far_and_collide_less_than_random() {
    let models = root().join("models");
    for path in nets::model_paths(&models) {
        assert!(path.is_file(), "shipped model missing: {}", path.display());
    }
    let config = config();
    let building = test_building();
    let seed = 1;
    let steps = 400;
    let mut agent = agent(&models, seed);
    let start = start_pose(&building, config.robot.radius_m, seed).unwrap();
    let mut log = RunLog::new(std::io::sink());
    let run =
        run_sim_episode(&building, &config, &mut agent, start, seed, steps, &mut log).unwrap();
    let random = random_baseline(&building, &config, seed, steps);
    let m = run.metrics(&building);
    eprintln!("subroutines: {m:?}\nrandom:      {random:?}");
    assert_eq!(m.steps, steps);
    assert!(m.forwards >= 100, "the agent should mostly move: {m:?}");
    assert!(
        m.max_geodesic_m >= 5.0 && m.max_geodesic_m > random.max_geodesic_m,
        "travels far: {m:?} vs random {random:?}"
    );
    assert!(
        m.collision_rate <= 0.5 * random.collision_rate,
        "collides far less than random: {m:?} vs random {random:?}"
    );
}

#[test]
fn the_same_seed_gives_the_same_run_log_in_the_simulator() {
    // The tiny fixture models take 32x24 frames, so this also exercises resizing 80x60 frames.
    let models = root().join("tests/fixtures/tiny");
    let config = config();
    let building = test_building();
    let log_of = |seed: u64| {
        let mut agent = agent(&models, seed);
        let start = start_pose(&building, config.robot.radius_m, seed).unwrap();
        let mut log = RunLog::new(Vec::new());
        let run =
            run_sim_episode(&building, &config, &mut agent, start, seed, 12, &mut log).unwrap();
        assert_eq!(run.report.poses.len(), 13);
        String::from_utf8(log.into_inner()).unwrap()
    };
    let a = log_of(3);
    assert_eq!(a, log_of(3), "same seed, same bytes");
    assert_ne!(a, log_of(4), "another seed, another run");
    assert_eq!(a.lines().count(), 12);
}
