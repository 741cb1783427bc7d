//! `vmsr goto --x METRES --y METRES`: drive to a point given relative to the robot's pose at
//! the start (x ahead, y to the left) with a goal task's models (μ `meta.onnx` chooses the
//! subroutine every L steps from the view and the goal, π `subroutine.onnx` runs it), on
//! whatever backend the config names: the simulator, a real Create 2 (the pose estimate is
//! the driver's wheel odometry), or the real driver on the built-in emulator (hardware in the
//! loop). `vmsr goto --area washroom`: drive into the nearest region of that kind of the
//! config's building with an AreaGoal policy (μ sees no goal vector: it finds the area from
//! what it sees), in the simulator or over the emulator, whose worlds know their regions. On
//! a Create 2 each step's log line has the driver's events and the battery, and a battery
//! below `[create2] min_battery_percent` ends the drive before its next step, as `vmsr
//! run`'s. Ends on success, when the budget is spent, on a stop signal, a safety stop, a low
//! battery or an error, each with its own exit status (`super::exit`); the wheels are always
//! left stopped.

use super::backend::{self, Job};
use super::exit;
use anyhow::bail;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;
use vmsr_runtime::config::{ActionMode, Config};
use vmsr_runtime::control::{AreaGoal, ControlLoop, GoalReport, PointGoal, RunLog, NOMINAL_TICK_S};
use vmsr_runtime::executor::{GoalAgent, GoalSettings};
use vmsr_runtime::hal::{Base, Camera};
use vmsr_runtime::map::{Building, GeodesicField, RegionKind};
use vmsr_runtime::nets::{self, GoalTask};
use vmsr_runtime::pose::Pose;

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct Args {
    /// Goal: metres ahead of the robot's start pose (negative: behind).
    #[arg(long, allow_hyphen_values = true, value_parser = super::arg::metres,
          required_unless_present_any = ["area", "area_at"], conflicts_with_all = ["area", "area_at"])]
    pub x: Option<f32>,
    /// Goal: the nearest region of this kind of the world (an AreaGoal policy): the config's
    /// building, or on a real robot the `--map`.
    #[arg(long, value_enum, value_name = "KIND", conflicts_with = "area_at")]
    pub area: Option<AreaArg>,
    /// Goal: the region of the world that holds the point `X,Y` (metres in the building's or
    /// the map's frame): a room of a named building, a part of a ROS map the loader cut at
    /// narrow passages.
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true, value_parser = point)]
    pub area_at: Option<[f32; 2]>,
    /// A real robot's world for an area goal: a ROS map (.yaml); the robot's odometry starts
    /// at `--start-x/--start-y/--start-heading` on it.
    #[arg(long, value_name = "MAP", requires = "start_x")]
    pub map: Option<PathBuf>,
    /// Goal: metres to the left of the robot's start pose (negative: to the right).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = super::arg::metres)]
    pub y: f32,
    /// Config file: backend (sim, or create2 with a port or "emulator"), robot, camera (its
    /// relative paths are read from its own folder).
    #[arg(long, default_value = "firmware_config/sim.toml")]
    pub config: PathBuf,
    /// Folder holding meta.onnx and subroutine.onnx (default: models/pointgoal, or
    /// models/areagoal with --area).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Steps before giving up (default: the task's, PointGoal 50, AreaGoal 100).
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
    /// Start x, metres in the building (simulated: default a random free pose from the seed;
    /// a real robot's on its `--map`).
    #[arg(long, allow_hyphen_values = true, requires = "start_y", value_parser = super::arg::metres)]
    pub start_x: Option<f32>,
    /// Start y, metres in the building or on the map.
    #[arg(long, allow_hyphen_values = true, requires = "start_x", value_parser = super::arg::metres)]
    pub start_y: Option<f32>,
    /// Start heading, degrees counter-clockwise from the building's (the map's) +x axis.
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

/// The region kinds an area goal can name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AreaArg {
    /// The kind the AreaGoal policy was trained for (paper §5.2).
    Washroom,
    Room,
    Corridor,
}

impl AreaArg {
    fn kind(self) -> RegionKind {
        match self {
            AreaArg::Washroom => RegionKind::Washroom,
            AreaArg::Room => RegionKind::Room,
            AreaArg::Corridor => RegionKind::Corridor,
        }
    }

    fn name(self) -> &'static str {
        match self {
            AreaArg::Washroom => "washroom",
            AreaArg::Room => "room",
            AreaArg::Corridor => "corridor",
        }
    }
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
    let task = if task_is_area(&args) {
        GoalTask::AreaGoal
    } else {
        GoalTask::PointGoal
    };
    let models = args.models.clone().unwrap_or_else(|| {
        PathBuf::from(match task {
            GoalTask::AreaGoal => "models/areagoal",
            GoalTask::PointGoal => "models/pointgoal",
        })
    });
    let (ahead, left) = (args.x.unwrap_or(0.0), args.y);
    // --log is checked against every input before anything is opened.
    if let Some(log) = &args.log {
        let inputs = super::output::Inputs::new()
            .config(&args.config, &config)
            .folder(&models);
        super::output::Outputs::new(inputs).file("--log", log)?;
    }
    let budget = args.budget.unwrap_or(task.default_budget());
    let radius = args.radius.unwrap_or(config.robot.step_m);
    anyhow::ensure!(
        radius.is_finite() && radius > 0.0,
        "--radius must be a positive number of metres, found {radius}"
    );
    let seed = args.seed.unwrap_or(config.agent.seed);
    let mut agent = load_goal_agent(&models, args.action.into(), seed, Some(task))?;
    let label = backend::label(&config);
    let robot_map = match (&args.map, label) {
        (Some(map), "create2") => Some(backend::load_map(map)?),
        (Some(_), _) => bail!(
            "--map is a real robot's world; the simulator's and the emulator's is the config's \
             [sim] building or map"
        ),
        (None, _) => None,
    };
    let robot_start = match &robot_map {
        Some(map) => {
            // Where odometry starts on the map: the map's free space, checked.
            let (x, y) = (args.start_x.unwrap_or(0.0), args.start_y.unwrap_or(0.0));
            anyhow::ensure!(
                map.disc_is_free(x, y, config.robot.radius_m),
                "start ({x}, {y}) is not free for the robot's {} m disc on {}",
                config.robot.radius_m,
                args.map
                    .as_deref()
                    .unwrap_or(std::path::Path::new(""))
                    .display()
            );
            Pose::new(x, y, args.start_heading.unwrap_or(0.0).to_radians())
        }
        None => {
            if label == "create2" && (args.start_x.is_some() || args.start_heading.is_some()) {
                bail!(
                    "--start-x/--start-y/--start-heading place a simulated robot, or a real one on \
                     its --map; without a map a real one starts where it stands"
                );
            }
            Pose::default()
        }
    };
    let area = if task == GoalTask::AreaGoal {
        Some(area_field(
            &config,
            &args.config,
            &args,
            robot_map.as_ref(),
        )?)
    } else {
        None
    };
    let log = match &args.log {
        Some(path) => RunLog::new(Box::new(super::output::create_log(path)?) as Box<dyn Write>),
        None => RunLog::new(Box::new(std::io::sink()) as Box<dyn Write>),
    };
    let mut drive = Drive {
        agent: &mut agent,
        log,
        ahead,
        left,
        area: area.clone(),
        radius,
        budget,
        frame: (config.camera.width, config.camera.height),
        min_battery_percent: super::run::min_battery_percent(&config),
        max_minutes: args.max_minutes,
        quiet: args.quiet,
    };
    let started = Instant::now();
    let place = |b: &Building| start(&args, b, &config, seed);
    let (report, _) = backend::run_on(&config, &args.config, seed, place, robot_start, &mut drive)?;
    let wall_s = started.elapsed().as_secs_f64();
    let goal = PointGoal::relative_to(&report.start, ahead, left, radius, budget);
    if args.json {
        let mut summary = serde_json::json!({
            "backend": label,
            "success": report.success,
            "steps": report.episode.steps,
            "budget": budget,
            "final_distance_m": report.final_distance_m,
            "collisions": report.episode.collisions,
            "forwards": report.episode.forwards,
            "start": report.start,
            "end": report.episode.poses.last(),
            "seed": seed,
            "action": format!("{:?}", args.action).to_lowercase(),
            "models": models,
            "config": args.config,
            "option_length": agent.subroutine_length(),
            "time_capped": report.episode.time_capped,
            "wall_s": wall_s,
            "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
        });
        match (args.area, args.area_at) {
            (Some(a), _) => summary["area"] = a.name().into(),
            (None, Some([x, y])) => summary["area_at"] = serde_json::json!({ "x": x, "y": y }),
            (None, None) => {
                summary["goal_relative"] = serde_json::json!({ "x": ahead, "y": left });
                summary["goal"] = serde_json::json!({ "x": goal.x, "y": goal.y });
                summary["radius_m"] = radius.into();
            }
        }
        outln!("{summary}")?;
    } else {
        match (args.area, args.area_at) {
            (Some(a), _) => outln!("goto ({label}): the nearest {}", a.name())?,
            (None, Some([x, y])) => outln!("goto ({label}): the region at ({x}, {y})")?,
            (None, None) => outln!(
                "goto ({label}): goal {ahead:.2} m ahead, {left:.2} m left, within {radius:.2} m"
            )?,
        }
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

/// Whether the goal is an area (`--area`, `--area-at`).
fn task_is_area(args: &Args) -> bool {
    args.area.is_some() || args.area_at.is_some()
}

/// `X,Y` in metres.
fn point(s: &str) -> Result<[f32; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [x, y] = parts.as_slice() else {
        return Err(format!("`{s}`: expected X,Y (metres)"));
    };
    Ok([super::arg::metres(x)?, super::arg::metres(y)?])
}

/// The field of the area goal in its world: the simulator's or the emulator's building or
/// map, or a real robot's `--map` (without one a real robot's world has no regions).
fn area_field(
    config: &Config,
    config_path: &std::path::Path,
    args: &Args,
    robot_map: Option<&Building>,
) -> anyhow::Result<Arc<GeodesicField>> {
    #[cfg(feature = "lab")]
    let loaded;
    let world = match robot_map {
        Some(map) => map,
        None if backend::label(config) == "create2" => bail!(
            "{}: an area goal needs a world whose regions are known: on a real robot its ROS \
             map (--map MAP --start-x X --start-y Y [--start-heading DEG]), else backend = \
             \"sim\" or [create2] port = \"emulator\"",
            config_path.display()
        ),
        None => {
            #[cfg(feature = "lab")]
            {
                loaded = backend::load_world(config)?;
                &loaded
            }
            #[cfg(not(feature = "lab"))]
            return Err(backend::no_lab(
                config_path,
                "an area goal in the simulator",
            ));
        }
    };
    let field = match (args.area, args.area_at) {
        (Some(a), _) => world.field_to(a.kind()).ok_or_else(|| {
            anyhow::anyhow!(
                "building `{}` has no {} region to drive to",
                world.name,
                a.name()
            )
        })?,
        (None, Some([x, y])) => {
            let region = world
                .region_at_point(x, y)
                .filter(|_| world.disc_is_free(x, y, 0.0))
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--area-at {x},{y}: not a free point of `{}` (outside it, or in a wall)",
                        world.name
                    )
                })?;
            world.field_to_regions(&[region.id]).ok_or_else(|| {
                anyhow::anyhow!(
                    "--area-at {x},{y}: region `{}` has no free cell",
                    region.name
                )
            })?
        }
        (None, None) => bail!("an area goal needs --area or --area-at"),
    };
    Ok(Arc::new(field))
}

/// Loads μ and π of a goal task, refusing a meta-controller trained for another task than
/// `want` (None: either).
pub(crate) fn load_goal_agent(
    models: &std::path::Path,
    action: ActionMode,
    seed: u64,
    want: Option<GoalTask>,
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
    if let Some(want) = want.filter(|&w| w != task) {
        let what = match want {
            GoalTask::PointGoal => "goto --x/--y drives to a point",
            GoalTask::AreaGoal => "goto --area drives to an area",
        };
        bail!(
            "{}: `vmsr.task` is \"{task}\", but {what} and needs a meta-controller trained for \
             \"{want}\"",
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
    /// An area goal's field (`--area`), instead of the point.
    area: Option<Arc<GeodesicField>>,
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
        let area = self.area.clone();
        let distance = move |r: &vmsr_runtime::control::StepRecord<'_>| {
            r.pose.map(|p| match &area {
                Some(field) => format!("area {:.2} m", field.distance_at(p.x, p.y)),
                None => format!("goal {:.2} m", goal.distance(&p)),
            })
        };
        if let Some(progress) = super::progress::callback(self.quiet, distance) {
            control = control.with_progress(progress);
        }
        let driven = match &self.area {
            Some(field) => {
                let area = AreaGoal {
                    field: Arc::clone(field),
                    budget: self.budget,
                };
                control.run_to_goal(agent, &area, &mut self.log)
            }
            None => control.run_to_goal(agent, &goal, &mut self.log),
        };
        driven.map_err(|e| super::run::ended(&e, super::backend::how_left(robot)).into())
    }
}
