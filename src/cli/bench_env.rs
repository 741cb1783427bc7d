//! `vmsr bench env`: goal-task environment steps per second on one thread, rendering, rewards,
//! geodesic fields and auto-resets included (a benchmark, not a test).
//!
//! Actions are uniformly random (seeded, drawn before timing), so episodes run to their budget
//! and resets, with their goal fields, are part of the figure.

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::sync::Arc;
use std::time::{Duration, Instant};
use vmsr_sim::bench::thread_cpu_seconds;
use vmsr_sim::splits;
use vmsr_sim::tasks::{GoalEnvConfig, RewardKind, Scoring, Task, VecEnv};

/// Rounds of resets timed before stepping (each resets every environment).
const RESET_ROUNDS: usize = 8;

#[derive(clap::Args)]
pub struct Args {
    /// `pointgoal` or `areagoal`.
    #[arg(long, default_value = "pointgoal", value_parser = |s: &str| Task::parse(s).map_err(|e| e.to_string()))]
    pub task: Task,
    /// Environments in the vector environment.
    #[arg(long, default_value_t = 8, value_parser = super::arg::count::<usize>(super::arg::MAX_THREADS))]
    pub envs: usize,
    /// Frame width in pixels.
    #[arg(long, default_value_t = 80, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub width: u32,
    /// Frame height in pixels.
    #[arg(long, default_value_t = 60, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub height: u32,
    /// `paper` or `habitat`.
    #[arg(long, default_value = "paper", value_parser = |s: &str| Scoring::parse(s).map_err(|e| e.to_string()))]
    pub scoring: Scoring,
    /// Building (see `vmsr sim list`).
    #[arg(long, default_value = "test")]
    pub building: String,
    /// Seconds to keep stepping.
    #[arg(long, default_value_t = 2.0, value_parser = super::arg::seconds(600.0))]
    pub seconds: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// What one run measured.
#[derive(Serialize)]
struct EnvBench {
    task: String,
    building: String,
    envs: usize,
    width: u32,
    height: u32,
    threads: u32,
    steps: u64,
    episodes: u64,
    seconds: f64,
    steps_per_second: f64,
    /// CPU time of this thread and steps per CPU second (the wall rate also counts time
    /// other processes held the core).
    cpu_seconds: Option<f64>,
    steps_per_cpu_second: Option<f64>,
    /// Seconds to build the environments (renderer scene, fields, search buffers).
    setup_seconds: f64,
    /// Milliseconds to draw one episode (start, goal, its bounded geodesic field) and render
    /// its first frame: the cost every auto-reset adds.
    reset_ms: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let task = args.task;
    let mut config = GoalEnvConfig::new(task);
    config.scoring = args.scoring;
    config.reward = RewardKind::Dense;
    config.camera.width = args.width;
    config.camera.height = args.height;
    let setup = Instant::now();
    let building = Arc::new(splits::building(&args.building)?);
    let mut env = VecEnv::new(building, config, args.envs, 0).context("cannot set up the envs")?;
    env.reset()?;
    let setup_seconds = setup.elapsed().as_secs_f64();
    let resets = Instant::now();
    for _ in 0..RESET_ROUNDS {
        env.reset()?;
    }
    let reset_ms = resets.elapsed().as_secs_f64() * 1e3 / (RESET_ROUNDS * args.envs) as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let actions: Vec<u8> = (0..args.envs * 4096)
        .map(|_| rng.random_range(0..4u8))
        .collect();
    let rounds = actions.chunks_exact(args.envs).collect::<Vec<_>>();
    let min_time = Duration::from_secs_f64(args.seconds);
    let cpu_start = thread_cpu_seconds();
    let start = Instant::now();
    let (mut steps, mut episodes) = (0u64, 0u64);
    'timed: loop {
        for round in &rounds {
            env.step(round)?;
            steps += args.envs as u64;
            episodes += env.dones().iter().map(|&d| u64::from(d)).sum::<u64>();
            if steps.is_multiple_of(args.envs as u64 * 64) && start.elapsed() >= min_time {
                break 'timed;
            }
        }
    }
    std::hint::black_box(env.frames());
    let seconds = start.elapsed().as_secs_f64().max(1e-9);
    let cpu_seconds = match (cpu_start, thread_cpu_seconds()) {
        (Some(a), Some(b)) if b > a => Some(b - a),
        _ => None,
    };
    let result = EnvBench {
        task: task.name().to_string(),
        building: args.building.clone(),
        envs: args.envs,
        width: args.width,
        height: args.height,
        threads: 1,
        steps,
        episodes,
        seconds,
        steps_per_second: steps as f64 / seconds,
        cpu_seconds,
        steps_per_cpu_second: cpu_seconds.map(|c| steps as f64 / c),
        setup_seconds,
        reset_ms,
    };
    if args.json {
        outln!("{}", serde_json::to_string(&result)?)?;
    } else {
        outln!(
            "{} in {} at {}x{}, {} envs, one thread: {:.0} steps/s ({} steps, {} episodes in {:.2} s; setup {:.2} s, {:.2} ms per reset)",
            result.task,
            result.building,
            result.width,
            result.height,
            result.envs,
            result.steps_per_second,
            result.steps,
            result.episodes,
            result.seconds,
            result.setup_seconds,
            result.reset_ms
        )?;
        if let Some(rate) = result.steps_per_cpu_second {
            outln!("{rate:.0} steps per CPU second")?;
        }
    }
    Ok(())
}
