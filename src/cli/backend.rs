//! The backend a config names, built once for every command that drives: the simulator, the
//! real driver on the built-in emulator (hardware in the loop), or a real Create 2 with a
//! camera source. A command says what to do with a camera and a base ([`Job`]); this file
//! says where they come from, makes every base stop for SIGINT and SIGTERM ([`StopOnSignal`],
//! the driver's interrupt flag), and reports where the world is known.
//!
//! The robot build (`--no-default-features`) has the real Create 2 only: a config naming the
//! simulator or the emulator is refused with a message that says how to get them.

use super::exit::{self, Cut, Ended};
use anyhow::{bail, Context};
use std::path::Path;
use std::sync::Arc;
use vmsr_runtime::action::Action;
use vmsr_runtime::camera::{CameraSource, RobotCamera};
use vmsr_runtime::config::{Backend, Config};
use vmsr_runtime::create2::link::Connector;
use vmsr_runtime::create2::{Create2, DriverError, SerialConnector};
use vmsr_runtime::executor::{AgentSettings, ExploreAgent, MAX_HIDDEN};
use vmsr_runtime::hal::{self, Base, Camera, ErrorType, Outcome};
use vmsr_runtime::map::Building;
use vmsr_runtime::nets::{self, Affordance, Subroutine};
use vmsr_runtime::pose::Pose;
use vmsr_runtime::telemetry::Telemetry;
#[cfg(feature = "lab")]
use {
    vmsr_runtime::config::Create2Config,
    vmsr_sim::camera::SimCamera,
    vmsr_sim::emulator::{EmulatorHandle, EmulatorOptions},
    vmsr_sim::render::Renderer,
    vmsr_sim::robot::read_pose,
    vmsr_sim::{splits, SimRobot},
};

/// The refusal of a laboratory back end by the robot build.
#[cfg(not(feature = "lab"))]
pub(crate) fn no_lab(config_path: &Path, what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: {what} needs the simulator, which the robot build leaves out; \
         use the full build (`cargo build --release`, default features)",
        config_path.display()
    )
}

/// What a command does once the backend has given it a camera and a base.
pub(crate) trait Job {
    type Output;
    /// `robot`: a Create 2 (real or emulated), so the log should carry wall-clock times.
    fn run<C: Camera, B: Base>(
        &mut self,
        camera: C,
        base: B,
        robot: bool,
    ) -> anyhow::Result<Self::Output>;
}

/// The simulated world a run happened in (none for a real robot).
#[cfg_attr(not(feature = "lab"), allow(dead_code))]
pub(crate) struct World {
    pub building: Arc<Building>,
    pub start: Pose,
    /// The emulator's true pose at the end, to compare with odometry (HIL only).
    pub truth: Option<Pose>,
}

/// Where a simulated robot (the simulator, the emulator) starts for `seed`: the evaluation's
/// random start pose (`run`, `record`). A real robot's odometry starts where it stands.
pub(crate) fn random_start(
    config: &Config,
    seed: u64,
) -> impl Fn(&Building) -> anyhow::Result<Pose> + '_ {
    #[cfg(feature = "lab")]
    return move |b: &Building| Ok(vmsr_sim::eval::start_pose(b, config.robot.radius_m, seed)?);
    #[cfg(not(feature = "lab"))]
    return move |_: &Building| {
        let _ = (config, seed);
        Ok(Pose::default())
    };
}

/// How a drive that ended early left the robot, for its message.
pub(crate) fn how_left(robot: bool) -> &'static str {
    if robot {
        "wheels stopped, the robot left in Passive"
    } else {
        "wheels stopped"
    }
}

/// "sim", "hil" or "create2", for summaries and output folder names.
pub(crate) fn label(config: &Config) -> &'static str {
    match (&config.backend, &config.create2) {
        (Backend::Create2, Some(k)) if k.is_emulator() => "hil",
        (Backend::Create2, _) => "create2",
        (Backend::Sim, _) => "sim",
    }
}

/// Runs `job` on the config's backend. `start` places a simulated robot (simulator and
/// emulator); a real one's odometry starts at `robot_start` (where it stands: the origin, or
/// its pose on a map).
pub(crate) fn run_on<J: Job>(
    config: &Config,
    config_path: &Path,
    seed: u64,
    start: impl Fn(&Building) -> anyhow::Result<Pose>,
    robot_start: Pose,
    job: &mut J,
) -> anyhow::Result<(J::Output, Option<World>)> {
    match config.backend {
        #[cfg(not(feature = "lab"))]
        Backend::Sim => {
            let _ = (seed, &start);
            Err(no_lab(config_path, "backend = \"sim\""))
        }
        #[cfg(feature = "lab")]
        Backend::Sim => {
            let building = Arc::new(load_world(config)?);
            let start = start(&building)?;
            let robot = SimRobot::new(Arc::clone(&building), &config.robot, start, seed);
            let camera = sim_camera(&building, config, robot.pose_handle())?;
            let out = job.run(camera, StopOnSignal(robot), false)?;
            let world = World {
                building,
                start,
                truth: None,
            };
            Ok((out, Some(world)))
        }
        Backend::Create2 => {
            let k = config
                .create2
                .as_ref()
                .context("backend = \"create2\" needs a [create2] section")?;
            let settings = k.driver_settings(&config.robot);
            if k.is_emulator() {
                #[cfg(not(feature = "lab"))]
                return Err(no_lab(config_path, "port = \"emulator\""));
                #[cfg(feature = "lab")]
                return run_on_emulator(config, k, seed, start, job);
            } else {
                if matches!(config.camera.source, CameraSource::Sim {}) {
                    bail!(
                        "{}: camera.source is \"sim\", but [create2] port = {:?} is a real robot; \
                         name a camera source (command, stdin, folder, v4l2) or set port = \"emulator\"",
                        config_path.display(),
                        k.port
                    );
                }
                let camera = robot_camera(config)?;
                let port = SerialConnector::new(&k.port, k.baud);
                let base = Create2::connect(port, settings, robot_start).map_err(|e| {
                    connect_error(e, format!("connecting to the Create 2 on {}", k.port))
                })?;
                stop_on_signals(&base)?;
                Ok((job.run(camera, StopOnSignal(base), true)?, None))
            }
        }
    }
}

/// Hardware in the loop: the real driver on the built-in emulator's pseudo-terminal, whose
/// wheels move a simulated robot; the camera renders the emulated pose (or is a real source).
#[cfg(feature = "lab")]
fn run_on_emulator<J: Job>(
    config: &Config,
    k: &Create2Config,
    seed: u64,
    start: impl Fn(&Building) -> anyhow::Result<Pose>,
    job: &mut J,
) -> anyhow::Result<(J::Output, Option<World>)> {
    let settings = k.driver_settings(&config.robot);
    let building = Arc::new(load_world(config)?);
    let start = start(&building)?;
    let emulator = spawn_emulator(&building, config, k, start, seed)?;
    let port = SerialConnector::new(emulator.path().to_string_lossy(), k.baud);
    let base = Create2::connect(port, settings, start)
        .map_err(|e| connect_error(e, "connecting to the emulator".into()))?;
    stop_on_signals(&base)?;
    let out = if matches!(config.camera.source, CameraSource::Sim {}) {
        let camera = sim_camera(&building, config, emulator.pose_handle())?;
        job.run(camera, StopOnSignal(base), true)
    } else {
        job.run(robot_camera(config)?, StopOnSignal(base), true)
    };
    let truth = read_pose(&emulator.pose_handle());
    emulator.shutdown();
    let world = World {
        building,
        start,
        truth: Some(truth),
    };
    Ok((out?, Some(world)))
}

/// A failed connect: a stop signal or the robot refusing Safe mode (on the charger, a wheel
/// dropped) has its own status; any other error keeps its causes.
fn connect_error(e: DriverError, what: String) -> anyhow::Error {
    match Cut::classify(exit::stop_signal(), hal::Error::kind(&e)) {
        Cut::Error => anyhow::Error::new(e).context(what),
        cut => Ended::with(cut, &format!("{what}: {e}"), "the wheels never moved").into(),
    }
}

/// SIGINT and SIGTERM raise the driver's interrupt flag: a move under way stops at its next
/// frame, and the driver, dropped, leaves the robot in Passive.
fn stop_on_signals<L: Connector>(base: &Create2<L>) -> anyhow::Result<()> {
    exit::raise_on_stop(base.interrupt_flag())
}

/// A base that starts no move after a stop signal: the simulator has no interrupt flag of its
/// own, and the driver's is only read once a move has begun.
pub(crate) struct StopOnSignal<B>(pub B);

/// A base's own error, or the move it refused because a stop signal had arrived.
#[derive(Debug)]
pub(crate) enum SignalError<E> {
    Base(E),
    Stopped(i32),
}

impl<E: std::fmt::Display> std::fmt::Display for SignalError<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SignalError::Base(e) => e.fmt(f),
            SignalError::Stopped(n) => write!(f, "no move after {}", exit::signal_name(*n)),
        }
    }
}

impl<E: std::error::Error> std::error::Error for SignalError<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SignalError::Base(e) => e.source(),
            SignalError::Stopped(_) => None,
        }
    }
}

impl<E: hal::Error> hal::Error for SignalError<E> {
    fn kind(&self) -> hal::ErrorKind {
        match self {
            SignalError::Base(e) => e.kind(),
            SignalError::Stopped(_) => hal::ErrorKind::Other,
        }
    }
}

impl<B: Base> ErrorType for StopOnSignal<B> {
    type Error = SignalError<B::Error>;
}

impl<B: Base> Base for StopOnSignal<B> {
    fn execute(&mut self, action: Action) -> Result<Outcome, Self::Error> {
        if let Some(signal) = exit::stop_signal() {
            return Err(SignalError::Stopped(signal));
        }
        self.0.execute(action).map_err(SignalError::Base)
    }
    fn pose(&self) -> Option<Pose> {
        self.0.pose()
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        self.0.stop().map_err(SignalError::Base)
    }
    fn telemetry(&self) -> Option<Telemetry> {
        self.0.telemetry()
    }
    fn set_move_sizes(&mut self, step_m: f32, turn_deg: f32) -> bool {
        self.0.set_move_sizes(step_m, turn_deg)
    }
}

#[cfg(feature = "lab")]
pub(crate) fn load_world(config: &Config) -> anyhow::Result<Building> {
    match &config.sim.map {
        Some(map) => load_map(map),
        None => splits::building(&config.sim.building)
            .with_context(|| format!("cannot make building `{}`", config.sim.building)),
    }
}

#[cfg(feature = "lab")]
pub(crate) fn sim_camera(
    building: &Arc<Building>,
    config: &Config,
    pose: vmsr_sim::robot::PoseHandle,
) -> anyhow::Result<SimCamera> {
    let renderer = Renderer::for_config(Arc::clone(building), config)?;
    Ok(SimCamera::new(renderer, pose))
}

pub(crate) fn robot_camera(config: &Config) -> anyhow::Result<RobotCamera> {
    let c = &config.camera;
    RobotCamera::open(&c.source, c.width, c.height)
        .with_context(|| format!("cannot open the camera source {:?}", c.source.kind()))
}

#[cfg(feature = "lab")]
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

/// A ROS map_server map, with the file named in any error (the runtime reads it: a robot's
/// area goal is a region of its building's map).
pub(crate) fn load_map(path: &Path) -> anyhow::Result<Building> {
    vmsr_runtime::map::rosmap::load(path)
        .with_context(|| format!("cannot load map {}", path.display()))
}

/// The exploration agent (α and π at batch 1) from a model folder, z and actions as the
/// config's `[agent]` says.
pub(crate) fn load_agent(
    models: &Path,
    config: &Config,
    seed: u64,
) -> anyhow::Result<ExploreAgent> {
    anyhow::ensure!(
        models.is_dir(),
        "model folder {} does not exist (set [agent] models in the config, a relative path \
         being read from the config's folder, or pass --models)",
        models.display()
    );
    let [_, aff_path, sub_path] = nets::model_paths(models);
    let affordance = Affordance::load(&aff_path, 1)?;
    let subroutine = Subroutine::load(&sub_path, 1, MAX_HIDDEN)?;
    let settings = AgentSettings {
        z: config.agent.z.clone(),
        action: config.agent.action,
        prev_action: config.agent.prev_action,
        seed,
    };
    ExploreAgent::new(affordance, subroutine, settings).map_err(|e| match e {
        // z comes from the config here: name the key.
        vmsr_runtime::executor::AgentError::FixedZOutOfRange { .. } => {
            anyhow::anyhow!("config key `agent.z`: {e} (models: {})", models.display())
        }
        e => e.into(),
    })
}
