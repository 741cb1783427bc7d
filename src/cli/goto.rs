//! `vmsr goto --x METRES --y METRES`: drive to a point given relative to the robot's pose at
//! the start (x ahead, y to the left) with a goal task's models (μ `meta.onnx` chooses the
//! subroutine every L steps from the view and the goal, π `subroutine.onnx` runs it), on
//! whatever backend the config names: the simulator, a real Create 2 (the pose estimate is
//! the driver's wheel odometry), or the real driver on the built-in emulator (hardware in the
//! loop). On a Create 2 each step's log line has the driver's events and the battery, and a
//! battery below `[create2] min_battery_percent` ends the drive before its next step, as
//! `vmsr run`'s. Ends on success, when the budget is spent, on a stop signal, a safety stop,
//! a low battery or an error, each with its own exit status (`super::exit`); the wheels are
//! always left stopped.

use super::backend::{self, Job};
use super::exit;
use anyhow::bail;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use vmsr_runtime::config::{ActionMode, Config};
use vmsr_runtime::control::{ControlLoop, GoalReport, PointGoal, RunLog, NOMINAL_TICK_S};
use vmsr_runtime::executor::{GoalAgent, GoalSettings};
use vmsr_runtime::hal::{Base, Camera};
use vmsr_runtime::map::Building;
use vmsr_runtime::nets::{self, GoalTask};
use vmsr_runtime::pose::Pose;

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct Args {
    /// Goal: metres ahead of the robot's start pose (negative: behind).
    #[arg(long, allow_hyphen_values = true, value_parser = super::arg::metres)]
    pub x: f32,
    /// Goal: metres to the left of the robot's start pose (negative: to the right).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = super::arg::metres)]
    pub y: f32,
    /// Config file: backend (sim, or create2 with a port or "emulator"), robot, camera (its
    /// relative paths are read from its own folder).
    #[arg(long, default_value = "firmware_config/sim.toml")]
    pub config: PathBuf,
    /// Folder holding meta.onnx (a PointGoal meta-controller) and subroutine.onnx.
    #[arg(long, default_value = "models/pointgoal")]
    pub models: PathBuf,
    /// Steps before giving up (default: the PointGoal task's, 50).
    #[arg(long, value_parser = super::arg::count::<u32>(super::arg::MAX_STEPS))]
    pub budget: Option<u32>,
    /// Success within this distance of the goal, metres (default: the robot's step_m).
    #[arg(long, value_parser = super::arg::positive_metres)]
    pub radius: Option<f32>,
    /// Seed for the sampling (and, simulated, the start pose); default: the config's.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sample z and actions from the softmaxes (as trained), or take the argmax.
    #[arg(long, value_enum, default_value_t = ActionArg::Sample)]
    pub action: ActionArg,
    /// Write the JSON-lines run log here (one line per step, as `vmsr explore`'s).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Print the summary as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Simulated start x, metres in the building (default: a random free pose from the seed).
    #[arg(long, allow_hyphen_values = true, requires = "start_y", value_parser = super::arg::metres)]
    pub start_x: Option<f32>,
    /// Simulated start y, metres in the building.
    #[arg(long, allow_hyphen_values = true, requires = "start_x", value_parser = super::arg::metres)]
    pub start_y: Option<f32>,
    /// Simulated start heading, degrees counter-clockwise from the building's +x axis.
    #[arg(long, allow_hyphen_values = true, value_parser = super::arg::degrees)]
    pub start_heading: Option<f32>,
    /// Give up, as when the budget is spent (exit 3), before any step that would start this
    /// many minutes or more after the first.
    #[arg(long, value_name = "MIN", value_parser = super::arg::minutes, allow_negative_numbers = true)]
    pub max_minutes: Option<f64>,
    /// No progress line on standard error.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ActionArg {
    Sample,
    Argmax,
}

impl From<ActionArg> for ActionMode {
    fn from(a: ActionArg) -> ActionMode {
        match a {
            ActionArg::Sample => ActionMode::Sample,
            ActionArg::Argmax => ActionMode::Argmax,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let config = Config::load(&args.config)?;
    // --log is checked against every input before anything is opened.
    if let Some(log) = &args.log {
        let inputs = super::output::Inputs::new()
            .config(&args.config, &config)
            .folder(&args.models);
        super::output::Outputs::new(inputs).file("--log", log)?;
    }
    let budget = args.budget.unwrap_or(GoalTask::PointGoal.default_budget());
    let radius = args.radius.unwrap_or(config.robot.step_m);
    anyhow::ensure!(
        radius.is_finite() && radius > 0.0,
        "--radius must be a positive number of metres, found {radius}"
    );
    let seed = args.seed.unwrap_or(config.agent.seed);
    let mut agent = load_goal_agent(&args.models, args.action.into(), seed)?;

    let label = backend::label(&config);
    if label == "create2" && (args.start_x.is_some() || args.start_heading.is_some()) {
        bail!("--start-x/--start-y/--start-heading place a simulated robot; a real one starts where it stands");
    }
    let log = match &args.log {
        Some(path) => RunLog::new(Box::new(super::output::create_log(path)?) as Box<dyn Write>),
        None => RunLog::new(Box::new(std::io::sink()) as Box<dyn Write>),
    };
    let mut drive = Drive {
        agent: &mut agent,
        log,
        ahead: args.x,
        left: args.y,
        radius,
        budget,
        frame: (config.camera.width, config.camera.height),
        min_battery_percent: super::run::min_battery_percent(&config),
        max_minutes: args.max_minutes,
        quiet: args.quiet,
    };
    let started = Instant::now();
    let place = |b: &Building| start(&args, b, &config, seed);
    let (report, _) = backend::run_on(&config, &args.config, seed, place, &mut drive)?;
    let wall_s = started.elapsed().as_secs_f64();
    let goal = PointGoal::relative_to(&report.start, args.x, args.y, radius, budget);
    if args.json {
        let summary = serde_json::json!({
            "backend": label,
            "success": report.success,
            "steps": report.episode.steps,
            "budget": budget,
            "final_distance_m": report.final_distance_m,
            "collisions": report.episode.collisions,
            "forwards": report.episode.forwards,
            "goal_relative": { "x": args.x, "y": args.y },
            "goal": { "x": goal.x, "y": goal.y },
            "radius_m": radius,
            "start": report.start,
            "end": report.episode.poses.last(),
            "seed": seed,
            "action": format!("{:?}", args.action).to_lowercase(),
            "models": args.models,
            "config": args.config,
            "option_length": agent.subroutine_length(),
            "time_capped": report.episode.time_capped,
            "wall_s": wall_s,
            "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
        });
        outln!("{summary}")?;
    } else {
        outln!(
            "goto ({label}): goal {:.2} m ahead, {:.2} m left, within {radius:.2} m",
            args.x,
            args.y
        )?;
        outln!(
            "success: {}, steps {} of {budget}{}, final distance to the goal {:.2} m (pose estimate)",
            if report.success { "yes" } else { "no" },
            report.episode.steps,
            if report.episode.time_capped {
                " (the time cap was reached)"
            } else {
                ""
            },
            report.final_distance_m
        )?;
        outln!(
            "collisions {}, forward moves {}, {:.1} s",
            report.episode.collisions,
            report.episode.forwards,
            wall_s
        )?;
    }
    Ok(if report.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(exit::BUDGET_SPENT)
    })
}

/// Loads μ and π for a point goal, refusing a meta-controller trained for another task.
pub(crate) fn load_goal_agent(
    models: &std::path::Path,
    action: ActionMode,
    seed: u64,
) -> anyhow::Result<GoalAgent> {
    anyhow::ensure!(
        models.is_dir(),
        "model folder {} does not exist (pass --models: a folder with {} and {})",
        models.display(),
        nets::META_FILE,
        nets::SUBROUTINE_FILE
    );
    let agent = GoalAgent::load(models, GoalSettings { action, seed })?;
    let task = agent.task();
    if task != GoalTask::PointGoal {
        bail!(
            "{}: `vmsr.task` is \"{task}\", but goto drives to a point and needs a meta-controller \
             trained for \"pointgoal\"",
            models.join(nets::META_FILE).display()
        );
    }
    Ok(agent)
}

/// The simulated start: `--start-x/--start-y/--start-heading` if given (and free), else the
/// seed's random free pose, as `vmsr explore` and `vmsr run` pick it.
fn start(args: &Args, building: &Building, config: &Config, seed: u64) -> anyhow::Result<Pose> {
    #[cfg(feature = "lab")]
    let mut pose = vmsr_sim::eval::start_pose(building, config.robot.radius_m, seed)?;
    #[cfg(not(feature = "lab"))]
    let mut pose = {
        let _ = seed;
        Pose::default()
    };
    if let (Some(x), Some(y)) = (args.start_x, args.start_y) {
        anyhow::ensure!(
            building.disc_is_free(x, y, config.robot.radius_m),
            "start ({x}, {y}) is not free for the robot's {} m disc in building `{}`",
            config.robot.radius_m,
            building.name
        );
        pose = Pose::new(x, y, pose.heading);
    }
    if let Some(h) = args.start_heading {
        pose = Pose::new(pose.x, pose.y, h.to_radians());
    }
    Ok(pose)
}

/// One drive to the goal, the same on every backend.
struct Drive<'a> {
    agent: &'a mut GoalAgent,
    log: RunLog<Box<dyn Write>>,
    ahead: f32,
    left: f32,
    radius: f32,
    budget: u32,
    frame: (u32, u32),
    /// Stop before a step below this battery percentage, where the base reports one (a
    /// robot's driver: the battery is also in the progress line, its events in the log).
    min_battery_percent: f64,
    /// `--max-minutes`.
    max_minutes: Option<f64>,
    quiet: bool,
}

impl Job for Drive<'_> {
    type Output = GoalReport;

    /// The goal is placed relative to the base's pose estimate at the start; on a robot the
    /// log has wall-clock times.
    fn run<C: Camera, B: Base>(
        &mut self,
        camera: C,
        base: B,
        robot: bool,
    ) -> anyhow::Result<GoalReport> {
        let Some(start) = base.pose() else {
            bail!("the base has no pose estimate; goto needs one to find the goal");
        };
        let goal = PointGoal::relative_to(&start, self.ahead, self.left, self.radius, self.budget);
        let agent = &mut *self.agent;
        let mut control = ControlLoop::new(camera, base, agent, self.frame, NOMINAL_TICK_S);
        if robot {
            control = control.with_wall_clock();
        }
        // A base that reports no battery (the simulator) never stops on it.
        control = control.with_low_battery_stop(self.min_battery_percent);
        if let Some(minutes) = self.max_minutes {
            control = control.with_time_cap(super::arg::cap(minutes));
        }
        // The distance left after each step, by the pose estimate.
        let distance = move |r: &vmsr_runtime::control::StepRecord<'_>| {
            r.pose.map(|p| format!("goal {:.2} m", goal.distance(&p)))
        };
        if let Some(progress) = super::progress::callback(self.quiet, distance) {
            control = control.with_progress(progress);
        }
        control
            .run_to_goal(agent, &goal, &mut self.log)
            .map_err(|e| {
                let left = if robot {
                    "wheels stopped, the robot left in Passive"
                } else {
                    "wheels stopped"
                };
                super::run::ended(&e, left).into()
            })
    }
}
