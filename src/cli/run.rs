//! `vmsr run --config FILE`: the control loop on whatever the config's backend names: the
//! simulator, a real Create 2 on a serial port with a camera source, or (`port =
//! "emulator"`) the real driver on the built-in emulator's pseudo-terminal with the camera
//! rendering the emulated pose (hardware in the loop). Writes `run.jsonl`, `summary.json` and
//! `report.png` (the picture `vmsr report` re-draws; and `trajectory.png` where the world is
//! known) into an output folder it prints, and a progress line per step on standard error
//! (`--quiet`: none). On a Create 2 each step's log line has the driver's events and the
//! battery, the summary their totals, and a battery below `[create2] min_battery_percent`
//! ends the run before its next step. `--max-minutes` caps a run's time: it ends cleanly before
//! the first step past the cap.
//! SIGINT (Ctrl-C) or SIGTERM stops the wheels and leaves the robot in Passive; a run cut
//! short, by a signal, a safety stop, a low battery or an error in the loop, still writes its
//! summary, which says how it ended (the exit statuses: `super::exit`).

use super::backend::{self, load_agent, Job};
use super::exit::{self, Cut, Ended};
use super::output;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vmsr_runtime::config::Config;
use vmsr_runtime::control::{ControlLoop, EpisodeReport, LoopError, RunLog, NOMINAL_TICK_S};
use vmsr_runtime::executor::ExploreAgent;
use vmsr_runtime::hal::{self, Base, Camera};
use vmsr_runtime::telemetry::Telemetry;

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct Args {
    /// Config file: backend, robot, camera source, [create2] port, agent (its relative paths
    /// are read from its own folder).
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
    /// Stop, cleanly (exit 0, `ended: "time cap"`), before any step that would start this many
    /// minutes or more after the first; a step under way is finished.
    #[arg(long, value_name = "MIN", value_parser = super::arg::minutes, allow_negative_numbers = true)]
    pub max_minutes: Option<f64>,
    /// Keep the frame each step's decision was made on, as captured, in OUT/frames/
    /// (000000.png, ...), for `vmsr replay OUT --models DIR`.
    #[arg(long)]
    pub record_frames: bool,
    /// No progress line on standard error.
    #[arg(long, short)]
    pub quiet: bool,
}

/// What a run writes into its folder; an earlier run's are removed before a new one starts.
const OUTPUTS: &[&str] = &[
    "run.jsonl",
    "summary.json",
    "trajectory.png",
    super::report::REPORT_PNG,
    // An earlier replay of the folder's earlier run.
    super::replay::REPLAY_PNG,
];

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
    // An earlier run's frames go whether this run records or not: frames beside a log they
    // do not belong to would replay as if they did.
    super::replay::clear_frames(&out, &config)?;
    if args.record_frames {
        let frames = out.join(super::replay::FRAMES);
        std::fs::create_dir_all(&frames)
            .with_context(|| format!("cannot create {}", frames.display()))?;
    }
    let started = Instant::now();
    let mut explore = Explore {
        agent,
        frame: (config.camera.width, config.camera.height),
        steps,
        out: &out,
        min_battery_percent: min_battery_percent(&config),
        max_minutes: args.max_minutes,
        record_frames: args.record_frames,
        quiet: args.quiet,
    };
    let (ran, world) = backend::run_on(
        &config,
        &args.config,
        seed,
        backend::random_start(&config, seed),
        vmsr_runtime::Pose::default(),
        &mut explore,
    )?;
    let Ran {
        report,
        end,
        telemetry,
    } = ran;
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
        "ended": "done",
        "exit_status": exit::SUCCESS,
        // What `vmsr replay` needs to decide as this run did.
        "agent": {
            "z": config.agent.z,
            "action": config.agent.action,
            "prev_action": config.agent.prev_action,
        },
    });
    if args.record_frames {
        summary["frames"] = super::replay::FRAMES.into();
    }
    if report.time_capped {
        summary["ended"] = "time cap".into();
    }
    if let Some(minutes) = args.max_minutes {
        summary["max_minutes"] = minutes.into();
    }
    if let Some(end) = &end {
        end.cut.describe(&mut summary);
        if !matches!(end.cut, exit::Cut::Signal(_)) {
            summary["error"] = end.to_string().into();
        }
    }
    // Where the base knew its pose before the first step (the track's first point).
    if report.poses.len() == report.steps as usize + 1 {
        summary["start"] = serde_json::to_value(report.poses[0])?;
    }
    if let Some((first, last)) = telemetry {
        describe_telemetry(&mut summary, &first, &last, explore.min_battery_percent);
    }
    outln!(
        "{label}: {} steps{}, forward moves {}, collisions {} ({:.1} %), {:.1} s",
        report.steps,
        if report.time_capped {
            format!(" of {steps} (the time cap was reached)")
        } else {
            String::new()
        },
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
    // The log is complete and closed: the picture is drawn from it as `vmsr report` would.
    super::report::write_for_run(&out, &summary)?;
    let path = out.join("summary.json");
    output::write_whole(&path, format!("{summary:#}\n").as_bytes())?;
    outln!("wrote {}", out.display())?;
    match end {
        None => Ok(()),
        Some(end) => Err(end.into()),
    }
}

/// `[create2] min_battery_percent` (0, never, without a `[create2]` section): the battery
/// below which a drive stops before its next step, where the base reports one.
pub(crate) fn min_battery_percent(config: &Config) -> f64 {
    config
        .create2
        .as_ref()
        .map_or(0.0, |k| k.min_battery_percent)
}

/// How a drive that the loop ended with `e` ended, `left` saying how the robot was left: a
/// low battery (unless a stop signal had arrived by then: the operator asked first), else as
/// the error's kind says (`run` and `goto` alike).
pub(crate) fn ended<CE: hal::Error, BE: hal::Error>(e: &LoopError<CE, BE>, left: &str) -> Ended {
    match e {
        LoopError::LowBattery {
            battery,
            percent,
            min_percent,
        } if exit::stop_signal().is_none() => {
            let why = format!(
                "{percent} % left ({} of {} mAh), below [create2] min_battery_percent \
                 = {min_percent}; charge the robot",
                battery.charge_mah, battery.capacity_mah
            );
            Ended::with(Cut::LowBattery, &why, left)
        }
        _ => Ended::of(e.kind(), e, left),
    }
}

/// The summary's `events` (each driver event's total over the run, named as in the log) and
/// `battery` (the first and last readings, and the run's minimum).
fn describe_telemetry(
    summary: &mut serde_json::Value,
    first: &Telemetry,
    last: &Telemetry,
    min_percent: f64,
) {
    let events: serde_json::Map<String, serde_json::Value> = last
        .events
        .since(&first.events)
        .iter()
        .map(|(event, n)| (event.name().to_string(), n.into()))
        .collect();
    summary["events"] = events.into();
    if let (Some(start), Some(end)) = (first.battery, last.battery) {
        summary["battery"] = serde_json::json!({
            "start": start,
            "end": end,
            "min_percent": min_percent,
        });
    }
}

/// One exploration episode, logged to `run.jsonl` in the output folder.
struct Explore<'a> {
    agent: ExploreAgent,
    frame: (u32, u32),
    steps: u32,
    out: &'a Path,
    /// Stop before a step below this battery percentage, where the base reports one.
    min_battery_percent: f64,
    /// `--max-minutes`.
    max_minutes: Option<f64>,
    /// `--record-frames`: each step's frame into `out/frames/`.
    record_frames: bool,
    quiet: bool,
}

/// What a run did, whatever ended it: the summary is written either way.
struct Ran {
    report: EpisodeReport,
    /// Why the loop ended early, if it did.
    end: Option<Ended>,
    /// A robot's telemetry when the run began and when it ended.
    telemetry: Option<(Telemetry, Telemetry)>,
}

impl Job for Explore<'_> {
    type Output = Ran;

    fn run<C: Camera, B: Base>(&mut self, camera: C, base: B, robot: bool) -> anyhow::Result<Ran> {
        let path = self.out.join("run.jsonl");
        let mut log = RunLog::new(super::output::create_log(&path)?);
        let agent = &mut self.agent;
        let mut control = ControlLoop::new(camera, base, agent, self.frame, NOMINAL_TICK_S);
        if robot {
            // A robot (or the emulator in real time): the log tells when each step happened.
            control = control.with_wall_clock();
        }
        // A base that reports no battery (the simulator) never stops on it.
        control = control.with_low_battery_stop(self.min_battery_percent);
        if let Some(minutes) = self.max_minutes {
            control = control.with_time_cap(super::arg::cap(minutes));
        }
        if let Some(progress) = super::progress::callback(self.quiet, |_| None) {
            control = control.with_progress(progress);
        }
        if self.record_frames {
            control = control.with_frame_sink(super::replay::frame_sink(self.out));
        }
        let first = control.telemetry();
        let mut report = EpisodeReport::default();
        let result = control.run_episode_into(agent, self.steps, &mut log, &mut report);
        let last = control.telemetry();
        // The progress line ends before anything else is printed.
        drop(control);
        let end = result.err().map(|e| {
            let left = format!(
                "{}; the log so far is in {}, the summary beside it",
                backend::how_left(robot),
                path.display()
            );
            ended(&e, &left)
        });
        Ok(Ran {
            report,
            end,
            telemetry: first.zip(last),
        })
    }
}
