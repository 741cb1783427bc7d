//! `vmsr run --config FILE`: the control loop on whatever the config's backend names: the
//! simulator, a real Create 2 on a serial port with a camera source, or (`port =
//! "emulator"`) the real driver on the built-in emulator's pseudo-terminal with the camera
//! rendering the emulated pose (hardware in the loop). Writes `run.jsonl` and `summary.json`
//! (and `trajectory.png` where the world is known) into an output folder it prints.
//! Ctrl-C stops the wheels and leaves the robot in Passive.

use super::explore::{load_agent, load_map};
use anyhow::{bail, Context};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use vmsr::agent::Agent;
use vmsr::camera::{CameraSource, RobotCamera};
use vmsr::config::{Backend, Config, Create2Config};
use vmsr::control::{ControlLoop, EpisodeReport, RunLog};
use vmsr::create2::emulator::{EmulatorHandle, EmulatorOptions};
use vmsr::create2::{Create2, SerialConnector};
use vmsr::eval::{start_pose, Rollout};
use vmsr::hal::{Base, Camera};
use vmsr::pose::Pose;
use vmsr::sim::camera::SimCamera;
use vmsr::sim::render::{CameraModel, Renderer};
use vmsr::sim::robot::read_pose;
use vmsr::sim::{splits, topdown, Building, SimRobot};

#[derive(clap::Args)]
pub struct Args {
    /// Config file: backend, robot, camera source, [create2] port, agent.
    #[arg(long, default_value = "firmware_config/create2.toml")]
    pub config: PathBuf,
    /// Ticks to run; default: the config's `[agent] steps`.
    #[arg(long)]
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

/// Seconds per tick written in the run log for the simulator (the robot logs real time).
const SIM_TICK_S: f64 = 0.1;

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = Config::load(&args.config)?;
    let steps = args.steps.unwrap_or(config.agent.steps);
    anyhow::ensure!(steps >= 1, "--steps must be at least 1");
    let seed = args.seed.unwrap_or(config.agent.seed);
    let models = args.models.clone().unwrap_or(config.agent.models.clone());
    let mut agent = load_agent(&models, &config, seed)?;
    let label = match (&config.backend, &config.create2) {
        (Backend::Create2, Some(k)) if k.is_emulator() => "hil",
        (Backend::Create2, _) => "create2",
        (Backend::Sim, _) => "sim",
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/run-{label}-{seed}")));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let frame = (config.camera.width, config.camera.height);
    let started = Instant::now();

    let (report, world) = match config.backend {
        Backend::Sim => {
            let building = Arc::new(load_world(&config)?);
            let start = start_pose(&building, config.robot.radius_m, seed);
            let robot = SimRobot::new(Arc::clone(&building), &config.robot, start, seed);
            let camera = sim_camera(&building, &config, robot.pose_handle())?;
            let report = drive(camera, robot, &mut agent, frame, steps, &out, None)?;
            (report, Some((building, start, None)))
        }
        Backend::Create2 => {
            let k = config
                .create2
                .as_ref()
                .context("backend = \"create2\" needs a [create2] section")?;
            let settings = k.driver_settings(&config.robot);
            if k.is_emulator() {
                let building = Arc::new(load_world(&config)?);
                let start = start_pose(&building, config.robot.radius_m, seed);
                let emulator = spawn_emulator(&building, &config, k, start, seed)?;
                let port = SerialConnector::new(emulator.path().to_string_lossy(), k.baud);
                let base = Create2::connect(port, settings, start)
                    .context("connecting to the emulator")?;
                let stop = base.interrupt_flag();
                let report = if matches!(config.camera.source, CameraSource::Sim {}) {
                    let camera = sim_camera(&building, &config, emulator.pose_handle())?;
                    drive(camera, base, &mut agent, frame, steps, &out, Some(stop))?
                } else {
                    let camera = robot_camera(&config)?;
                    drive(camera, base, &mut agent, frame, steps, &out, Some(stop))?
                };
                let truth = read_pose(&emulator.pose_handle());
                emulator.shutdown();
                (report, Some((building, start, Some(truth))))
            } else {
                if matches!(config.camera.source, CameraSource::Sim {}) {
                    bail!(
                        "{}: camera.source is \"sim\", but [create2] port = {:?} is a real robot; \
                         name a camera source (command, stdin, folder, v4l2) or set port = \"emulator\"",
                        args.config.display(),
                        k.port
                    );
                }
                let camera = robot_camera(&config)?;
                let port = SerialConnector::new(&k.port, k.baud);
                let base = Create2::connect(port, settings, Pose::default())
                    .with_context(|| format!("connecting to the Create 2 on {}", k.port))?;
                let stop = base.interrupt_flag();
                let report = drive(camera, base, &mut agent, frame, steps, &out, Some(stop))?;
                (report, None)
            }
        }
    };
    let wall_s = started.elapsed().as_secs_f64();

    let mut summary = serde_json::json!({
        "backend": label,
        "config": args.config,
        "models": models,
        "seed": seed,
        "steps": report.steps,
        "forwards": report.forwards,
        "collisions": report.collisions,
        "collision_rate": if report.forwards > 0 { report.collisions as f64 / report.forwards as f64 } else { 0.0 },
        "wall_s": wall_s,
        "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
    });
    println!(
        "{label}: {} steps, forward moves {}, collisions {} ({:.1} %), {:.1} s",
        report.steps,
        report.forwards,
        report.collisions,
        summary["collision_rate"].as_f64().unwrap_or(0.0) * 100.0,
        wall_s
    );
    if let Some((building, start, truth)) = world {
        let rollout = Rollout { start, report };
        let m = rollout.metrics(&building);
        println!(
            "max geodesic distance from start {:.2} m, ADT {:.2} m",
            m.max_geodesic_m, m.adt_m
        );
        summary["metrics"] = serde_json::to_value(m)?;
        if let (Some(truth), Some(odo)) = (truth, rollout.report.poses.last()) {
            let drift = truth.distance(odo);
            println!("odometry drift from the emulated pose at the end {drift:.3} m");
            summary["odometry_drift_m"] = drift.into();
        }
        let png = out.join("trajectory.png");
        topdown::draw(&building, &[&rollout.report.poses])
            .save(&png)
            .with_context(|| format!("cannot write {}", png.display()))?;
    }
    let path = out.join("summary.json");
    std::fs::write(&path, format!("{summary:#}\n"))
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}

/// The loop, generic over the camera and base the config chose.
fn drive<C: Camera, B: Base>(
    camera: C,
    base: B,
    agent: &mut Agent,
    frame: (u32, u32),
    steps: u32,
    out: &Path,
    interrupt: Option<Arc<AtomicBool>>,
) -> anyhow::Result<EpisodeReport> {
    if let Some(flag) = interrupt.clone() {
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
            .context("cannot install the Ctrl-C handler")?;
    }
    let path = out.join("run.jsonl");
    let file = std::fs::File::create(&path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    let mut log = RunLog::new(BufWriter::new(file));
    let mut control = ControlLoop::new(camera, base, agent, frame, SIM_TICK_S);
    if interrupt.is_some() {
        // A robot (or the emulator in real time): the log tells when each step happened.
        control = control.with_wall_clock();
    }
    let report = control.run_episode(agent, steps, &mut log).map_err(|e| {
        anyhow::anyhow!(
            "{e} (wheels stopped; the log so far is in {})",
            path.display()
        )
    })?;
    Ok(report)
}

pub(crate) fn load_world(config: &Config) -> anyhow::Result<Building> {
    match &config.sim.map {
        Some(map) => load_map(map),
        None => splits::building(&config.sim.building)
            .with_context(|| format!("cannot make building `{}`", config.sim.building)),
    }
}

pub(crate) fn sim_camera(
    building: &Arc<Building>,
    config: &Config,
    pose: vmsr::sim::robot::PoseHandle,
) -> anyhow::Result<SimCamera> {
    let renderer = Renderer::new(Arc::clone(building), CameraModel::from(&config.camera))?;
    Ok(SimCamera::new(renderer, pose))
}

pub(crate) fn robot_camera(config: &Config) -> anyhow::Result<RobotCamera> {
    let c = &config.camera;
    RobotCamera::open(&c.source, c.width, c.height)
        .with_context(|| format!("cannot open the camera source {:?}", c.source.kind()))
}

pub(crate) fn spawn_emulator(
    building: &Arc<Building>,
    config: &Config,
    k: &Create2Config,
    start: Pose,
    seed: u64,
) -> anyhow::Result<EmulatorHandle> {
    let mut options = EmulatorOptions::new(start);
    options.radius_m = config.robot.radius_m;
    options.time_scale = k.time_scale;
    options.seed = seed;
    EmulatorHandle::spawn(Arc::clone(building), options).context("cannot start the emulator")
}
