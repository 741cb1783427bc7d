//! `vmsr explore`: the main job. Runs the shipped subroutines in a simulated building, prints a
//! short summary (steps, forwards, collisions, collision rate, max geodesic distance from the
//! start, ADT) and writes `run.jsonl`, `trajectory.png` and `summary.json` into an output
//! folder whose path it prints. Defaults come from the config (`firmware_config/sim.toml`).

use super::backend::{load_agent, load_map};
use super::output;
use anyhow::{bail, Context};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use vmsr_runtime::config::{Backend, Config};
use vmsr_runtime::control::RunLog;
use vmsr_sim::eval::{run_sim_episode, start_pose};
use vmsr_sim::{splits, topdown, Building};

#[derive(clap::Args)]
pub struct Args {
    /// Config file (robot, camera, building, agent).
    #[arg(long, default_value = "firmware_config/sim.toml")]
    pub config: PathBuf,
    /// A named building (see `vmsr sim list`); default: the config's `[sim] building`.
    #[arg(long)]
    pub building: Option<String>,
    /// A ROS map_server YAML to explore instead of a named building.
    #[arg(long, conflicts_with = "building")]
    pub map: Option<PathBuf>,
    /// Episode length; default: the config's `[agent] steps` (408).
    #[arg(long, value_parser = super::arg::count::<u32>(super::arg::MAX_STEPS))]
    pub steps: Option<u32>,
    /// Seed for the start pose and the agent's sampling; default: the config's `[agent] seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder; default `runs/explore-<building>-<seed>/`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Model folder; default: the config's `[agent] models`.
    #[arg(long)]
    pub models: Option<PathBuf>,
}

/// What a run writes into its folder; an earlier run's are removed before a new one starts.
const OUTPUTS: &[&str] = &["run.jsonl", "summary.json", "trajectory.png"];

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = Config::load(&args.config)?;
    if config.backend != Backend::Sim {
        bail!(
            "{}: backend is {:?}; `vmsr explore` drives the simulator and needs backend = \"sim\"",
            args.config.display(),
            config.backend
        );
    }
    let steps = args.steps.unwrap_or(config.agent.steps);
    anyhow::ensure!(steps >= 1, "--steps must be at least 1");
    let seed = args.seed.unwrap_or(config.agent.seed);
    let models = args.models.clone().unwrap_or(config.agent.models.clone());
    let building = Arc::new(load_building(&args, &config)?);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/explore-{}-{seed}", building.name)));

    // Every output is checked against every input before anything is written or removed.
    let mut inputs = output::Inputs::new()
        .config(&args.config, &config)
        .folder(&models);
    if let Some(map) = &args.map {
        inputs = inputs.map(map);
    }
    let folder = output::Outputs::new(inputs).folder("--out", &out, OUTPUTS)?;

    let mut agent = load_agent(&models, &config, seed)?;
    let start = start_pose(&building, config.robot.radius_m, seed)?;
    let _folder = folder.create()?;
    let log_path = out.join("run.jsonl");
    let mut log = RunLog::new(output::create_log(&log_path)?);

    let started = Instant::now();
    let rollout = run_sim_episode(&building, &config, &mut agent, start, seed, steps, &mut log)
        .with_context(|| format!("exploring {}", building.name))?;
    let wall_s = started.elapsed().as_secs_f64();
    let m = rollout.metrics(&building);

    let picture = topdown::draw(&building, &[&rollout.report.poses]);
    let png = out.join("trajectory.png");
    output::save_png(&png, &picture)?;
    let summary = serde_json::json!({
        "building": building.name,
        "seed": seed,
        "steps": steps,
        "start": rollout.start,
        "models": models,
        "config": args.config,
        "z": config.agent.z,
        "action": config.agent.action,
        "metrics": m,
        "timing": {
            "wall_s": wall_s,
            "tick_mean_ms": wall_s * 1e3 / steps as f64,
        },
        "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
    });
    let summary_path = out.join("summary.json");
    output::write_whole(&summary_path, format!("{summary:#}\n").as_bytes())?;

    outln!(
        "explored {} for {} steps (seed {seed})",
        building.name,
        m.steps
    )?;
    outln!(
        "forward moves {}, collisions {}, collision rate {:.1} %",
        m.forwards,
        m.collisions,
        m.collision_rate * 100.0
    )?;
    outln!(
        "max geodesic distance from start {:.2} m, ADT {:.2} m",
        m.max_geodesic_m,
        m.adt_m
    )?;
    outln!("wrote {}", out.display())?;
    Ok(())
}

fn load_building(args: &Args, config: &Config) -> anyhow::Result<Building> {
    if let Some(map) = args.map.as_ref().or(config.sim.map.as_ref()) {
        if args.building.is_none() {
            return load_map(map);
        }
    }
    let name = args.building.as_deref().unwrap_or(&config.sim.building);
    splits::building(name).with_context(|| format!("cannot make building `{name}`"))
}
