//! `vmsr run --config FILE`: the control loop on whatever the config's backend names: the
//! simulator, a real Create 2 on a serial port with a camera source, or (`port =
//! "emulator"`) the real driver on the built-in emulator's pseudo-terminal with the camera
//! rendering the emulated pose (hardware in the loop). Writes `run.jsonl` and `summary.json`
//! (and `trajectory.png` where the world is known) into an output folder it prints.
//! Ctrl-C stops the wheels and leaves the robot in Passive.

use super::backend::{self, load_agent, Job};
use super::output;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vmsr_runtime::config::Config;
use vmsr_runtime::control::{ControlLoop, EpisodeReport, RunLog, NOMINAL_TICK_S};
use vmsr_runtime::executor::ExploreAgent;
use vmsr_runtime::hal::{Base, Camera};
use vmsr_runtime::map::Building;

#[derive(clap::Args)]
pub struct Args {
    /// Config file: backend, robot, camera source, [create2] port, agent.
    #[arg(long, default_value = "firmware_config/create2.toml")]
    pub config: PathBuf,
    /// Ticks to run; default: the config's `[agent] steps`.
    #[arg(long, value_parser = super::arg::count::<u32>(super::arg::MAX_STEPS))]
    pub steps: Option<u32>,
    /// Seed for the agent's sampling (and, simulated, the start pose).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder; default `runs/run-<backend>-<seed>/`.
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
    let steps = args.steps.unwrap_or(config.agent.steps);
    anyhow::ensure!(steps >= 1, "--steps must be at least 1");
    let seed = args.seed.unwrap_or(config.agent.seed);
    let models = args.models.clone().unwrap_or(config.agent.models.clone());
    let agent = load_agent(&models, &config, seed)?;
    let label = backend::label(&config);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/run-{label}-{seed}")));
    // Every output is checked against every input before anything is written or removed;
    // the folder, if made here, goes again while empty (a run that failed before its log).
    let inputs = output::Inputs::new()
        .config(&args.config, &config)
        .folder(&models);
    let _folder = output::Outputs::new(inputs)
        .folder("--out", &out, OUTPUTS)?
        .create()?;
    let started = Instant::now();
    let mut explore = Explore {
        agent,
        frame: (config.camera.width, config.camera.height),
        steps,
        out: &out,
    };
    #[cfg(feature = "lab")]
    let start = |b: &Building| Ok(vmsr_sim::eval::start_pose(b, config.robot.radius_m, seed)?);
    #[cfg(not(feature = "lab"))]
    let start = |_: &Building| Ok(vmsr_runtime::Pose::default());
    let (report, world) = backend::run_on(&config, &args.config, seed, start, &mut explore)?;
    let wall_s = started.elapsed().as_secs_f64();

    #[cfg_attr(not(feature = "lab"), allow(unused_mut))]
    let mut summary = serde_json::json!({
        "backend": label,
        "config": args.config,
        "models": models,
        "seed": seed,
        "steps": report.steps,
        "forwards": report.forwards,
        "collisions": report.collisions,
        "forward_collisions": report.forward_collisions,
        "collision_rate": report.collision_rate(),
        "wall_s": wall_s,
        "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
    });
    outln!(
        "{label}: {} steps, forward moves {}, collisions {} ({:.1} %), {:.1} s",
        report.steps,
        report.forwards,
        report.forward_collisions,
        summary["collision_rate"].as_f64().unwrap_or(0.0) * 100.0,
        wall_s
    )?;
    #[cfg(not(feature = "lab"))]
    let _ = world;
    #[cfg(feature = "lab")]
    if let Some(backend::World {
        building,
        start,
        truth,
    }) = world
    {
        let rollout = vmsr_sim::eval::Rollout { start, report };
        let m = rollout.metrics(&building);
        outln!(
            "max geodesic distance from start {:.2} m, ADT {:.2} m",
            m.max_geodesic_m,
            m.adt_m
        )?;
        summary["metrics"] = serde_json::to_value(m)?;
        if let (Some(truth), Some(odo)) = (truth, rollout.report.poses.last()) {
            let drift = truth.distance(odo);
            outln!("odometry drift from the emulated pose at the end {drift:.3} m")?;
            summary["odometry_drift_m"] = drift.into();
        }
        let png = out.join("trajectory.png");
        output::save_png(
            &png,
            &vmsr_sim::topdown::draw(&building, &[&rollout.report.poses]),
        )?;
    }
    let path = out.join("summary.json");
    output::write_whole(&path, format!("{summary:#}\n").as_bytes())?;
    outln!("wrote {}", out.display())?;
    Ok(())
}

/// One exploration episode, logged to `run.jsonl` in the output folder.
struct Explore<'a> {
    agent: ExploreAgent,
    frame: (u32, u32),
    steps: u32,
    out: &'a Path,
}

impl Job for Explore<'_> {
    type Output = EpisodeReport;

    fn run<C: Camera, B: Base>(
        &mut self,
        camera: C,
        base: B,
        robot: bool,
    ) -> anyhow::Result<EpisodeReport> {
        let path = self.out.join("run.jsonl");
        let mut log = RunLog::new(super::output::create_log(&path)?);
        let agent = &mut self.agent;
        let mut control = ControlLoop::new(camera, base, agent, self.frame, NOMINAL_TICK_S);
        if robot {
            // A robot (or the emulator in real time): the log tells when each step happened.
            control = control.with_wall_clock();
        }
        control
            .run_episode(agent, self.steps, &mut log)
            .map_err(|e| {
                anyhow::anyhow!(
                    "{e} (wheels stopped; the log so far is in {})",
                    path.display()
                )
            })
    }
}
