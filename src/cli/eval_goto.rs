//! `vmsr eval goto`: the success rate of a goal task's models (μ `meta.onnx` and π
//! `subroutine.onnx`) on the task they were trained for (`vmsr.task`: PointGoal, or AreaGoal
//! to the nearest washroom) over episodes of the test building sampled as the Python trainer
//! samples them (`vmsr_env.VecEnv(task=..., building=..., n=min(episodes, envs), seed=...)`:
//! the paper robot and camera, 80x60, paper scoring, budget 50 or 100). Prints a Markdown
//! table; `--json FILE` writes every figure and episode (same seed, same bytes).

use super::eval::write;
use super::goto::{load_goal_agent, ActionArg};
use anyhow::Context;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use vmsr_runtime::nets::GoalTask;
use vmsr_sim::eval::goto::{markdown, run_goal_task, summarise, GotoEvalSettings};
use vmsr_sim::splits;
use vmsr_sim::tasks::Task;

#[derive(clap::Args)]
pub struct Args {
    /// Folder holding meta.onnx (a PointGoal or AreaGoal meta-controller) and subroutine.onnx
    /// (`models/areagoal` for the AreaGoal policy).
    #[arg(long, default_value = "models/pointgoal")]
    pub models: PathBuf,
    /// A named building (see `vmsr sim list`); the paper evaluates goal tasks in `test`.
    #[arg(long, default_value = "test")]
    pub building: String,
    /// Episodes to evaluate.
    #[arg(long, default_value_t = 200, value_parser = super::arg::count::<usize>(1_000_000))]
    pub episodes: usize,
    /// Environments stepped together (the trainer's `--envs`); they decide which episodes
    /// are drawn, so keep it equal to the trainer's to compare.
    #[arg(long, default_value_t = 32, value_parser = super::arg::count::<usize>(vmsr_sim::tasks::vec_env::MAX_ENVS as u64))]
    pub envs: usize,
    /// Seed of the episodes (environment i gets seed + i), the sampling and the intervals.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps per episode (default: the task's, PointGoal 50, AreaGoal 100).
    #[arg(long, value_parser = super::arg::count::<u32>(super::arg::MAX_STEPS))]
    pub budget: Option<u32>,
    /// Sample z and actions from the softmaxes (as trained), or take the argmax.
    #[arg(long, value_enum, default_value_t = ActionArg::Sample)]
    pub action: ActionArg,
    /// Also write the results (settings, figures, every episode) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    // --json is checked against the model folder before anything runs.
    if let Some(json) = &args.json {
        let inputs = super::output::Inputs::new().folder(&args.models);
        super::output::Outputs::new(inputs).file("--json", json)?;
    }
    let agent = load_goal_agent(&args.models, args.action.into(), args.seed, None)?;
    let (task, name) = match agent.task() {
        GoalTask::PointGoal => (Task::PointGoal, "PointGoal"),
        GoalTask::AreaGoal => (Task::AreaGoal(vmsr_sim::RegionKind::Washroom), "AreaGoal"),
    };
    let option_length = agent.subroutine_length();
    let producer = agent
        .executor()
        .chooser()
        .net()
        .model()
        .contract()
        .producer
        .clone();
    let (mut policy, mut rng) = agent.into_parts();
    let building = Arc::new(
        splits::building(&args.building)
            .with_context(|| format!("cannot make building `{}`", args.building))?,
    );
    let settings = GotoEvalSettings {
        episodes: args.episodes,
        envs: args.envs,
        seed: args.seed,
        budget: args.budget,
    };
    let started = Instant::now();
    let episodes = run_goal_task(
        &mut policy,
        &mut rng,
        Arc::clone(&building),
        task,
        &settings,
    )
    .with_context(|| format!("evaluating {name} in {}", building.name))?;
    let wall_s = started.elapsed().as_secs_f64();
    let summary = summarise(&episodes, args.seed);
    outln!(
        "{name} in {} ({} episodes, {} envs, seed {}, L = {option_length}):\n",
        building.name,
        args.episodes,
        args.envs.min(args.episodes),
        args.seed
    )?;
    print!("{}", markdown(&summary));
    outln!("\n{:.1} s", wall_s)?;
    if let Some(path) = &args.json {
        let json = serde_json::json!({
            "task": task.name(),
            "building": building.name,
            "episodes": args.episodes,
            "envs": args.envs.min(args.episodes),
            "seed": args.seed,
            "budget": args.budget.unwrap_or(task.default_budget()),
            "action": format!("{:?}", args.action).to_lowercase(),
            "models": args.models,
            "producer": producer,
            "option_length": option_length,
            "summary": summary,
            "per_episode": episodes,
            "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
        });
        write(path, format!("{json:#}\n").as_bytes())?;
        outln!("wrote {}", path.display())?;
    }
    Ok(())
}
