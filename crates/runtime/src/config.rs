//! Typed configuration from `firmware_config/*.toml`.
//!
//! Unknown keys are refused by serde (`deny_unknown_fields`, the message names the key), and
//! every number is range-checked in [`Config::validate`], which names the key that is wrong.
//! The `backend` key chooses the simulator or the real robot without touching code.
//!
//! A relative path in a config file (`[agent] models`, `[sim] map`, a camera folder, device or
//! program path, a serial port) is read from the folder of the file itself, the file a symbolic
//! link points at, not the working directory: a config and what it names move together, and a
//! service started from anywhere finds them. [`Config::load`] resolves them once; absolute
//! paths are kept as written, and paths given on the command line stay relative to the working
//! directory.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Why a config file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not a regular file (a FIFO, a device, a folder), too large, or not UTF-8.
    #[error(transparent)]
    Input(#[from] crate::input::InputError),
    #[error("config {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("config {path}: key `{key}` = {value}: {expected}")]
    Range {
        path: PathBuf,
        key: &'static str,
        value: String,
        expected: &'static str,
    },
    /// Two keys that each choose the same thing: one would be silently ignored.
    #[error("config {path}: keys `{first}` and `{second}` are both set: {why}")]
    Conflict {
        path: PathBuf,
        first: &'static str,
        second: &'static str,
        why: &'static str,
    },
    /// A key that only another backend reads: it would be silently ignored here.
    #[error("config {path}: key `{key}`: {why}")]
    NotUsed {
        path: PathBuf,
        key: &'static str,
        why: &'static str,
    },
}

/// Most steps of one episode (`agent.steps`), as `--steps` allows: about 18 days of a robot at
/// 1.6 s a move; the run's track is preallocated from it.
pub const MAX_STEPS: u32 = 1_000_000;

/// Which world the control loop runs against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The built-in simulator, stepped directly.
    Sim,
    /// An iRobot Create 2 over a serial port (a real robot or the emulator's pty).
    Create2,
}

/// The whole config file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub backend: Backend,
    pub robot: RobotConfig,
    pub camera: CameraConfig,
    #[serde(default)]
    pub sim: SimConfig,
    #[serde(default)]
    pub agent: AgentConfig,
    /// Needed when `backend = "create2"`.
    pub create2: Option<Create2Config>,
}

/// The Create 2 driver (`backend = "create2"`): the port and how moves are executed. Every
/// key but `port` may be left out.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Create2Config {
    /// Serial port of the robot (`/dev/ttyUSB0`), or `"emulator"` to start the built-in
    /// emulator on a pseudo-terminal over the `[sim]` world (hardware in the loop).
    pub port: String,
    pub baud: u32,
    /// Cruise wheel speed of forward steps, mm/s (the OI's limit is 500).
    pub speed_mm_s: f64,
    /// Cruise wheel speed of turns, mm/s.
    pub turn_speed_mm_s: f64,
    /// Wheel speed at the start and end of every move, mm/s.
    pub min_speed_mm_s: f64,
    /// Ramp acceleration, mm/s².
    pub accel_mm_s2: f64,
    /// Distance backed off after a bump or cliff, metres.
    pub backoff_m: f64,
    /// No valid sensor frame for this long stops the wheels and reconnects.
    pub frame_timeout_ms: u64,
    /// How long the robot has to answer Start / Safe / Stream.
    pub connect_timeout_ms: u64,
    /// Reconnect attempts after a hang-up or silence (backoff doubles from
    /// `reconnect_backoff_ms`).
    pub reconnect_attempts: u32,
    pub reconnect_backoff_ms: u64,
    /// A move taking longer than this stops the run (wheels stuck).
    pub action_timeout_s: f64,
    /// Emulated time per real second when `port = "emulator"` (faster-than-real-time tests).
    pub time_scale: f64,
    /// `vmsr run` and `vmsr goto` stop, wheels stopped and the robot left in Passive, before a
    /// step when the battery is below this percentage of its capacity (0: never).
    pub min_battery_percent: f64,
    /// Real distance over what the encoders' nominal 0.4446 mm a count says (1: the OI
    /// spec's wheels). Odometry, and so every step, uses it; `vmsr create2 calibrate
    /// --measure step` writes it.
    pub distance_scale: f64,
    /// Real rotation over what the encoders say with the nominal 235 mm wheel base;
    /// `vmsr create2 calibrate --measure turn` writes it.
    pub turn_scale: f64,
}

/// The range a calibration scale may take: a factor 2 off is a wrong count or a wrong unit,
/// not a robot.
pub const SCALE_RANGE: std::ops::RangeInclusive<f64> = 0.5..=2.0;

impl Default for Create2Config {
    /// The driver's own defaults, so they are written down once (`DriverSettings::default`).
    fn default() -> Self {
        let d = crate::create2::DriverSettings::default();
        Create2Config {
            port: String::new(),
            baud: 115_200,
            speed_mm_s: d.speed_mm_s,
            turn_speed_mm_s: d.turn_speed_mm_s,
            min_speed_mm_s: d.min_speed_mm_s,
            accel_mm_s2: d.accel_mm_s2,
            backoff_m: d.backoff_mm / 1000.0,
            frame_timeout_ms: d.frame_timeout.as_millis() as u64,
            connect_timeout_ms: d.connect_timeout.as_millis() as u64,
            reconnect_attempts: d.reconnect_attempts,
            reconnect_backoff_ms: d.reconnect_backoff.as_millis() as u64,
            action_timeout_s: d.action_timeout.as_secs_f64(),
            time_scale: 1.0,
            min_battery_percent: DEFAULT_MIN_BATTERY_PERCENT,
            distance_scale: 1.0,
            turn_scale: 1.0,
        }
    }
}

/// `[create2] min_battery_percent` when left out: a Create 2's battery has some minutes of
/// driving left at 15 %, enough to be carried or driven to its charger.
pub const DEFAULT_MIN_BATTERY_PERCENT: f64 = 15.0;

impl Create2Config {
    /// True when the port is the built-in emulator.
    pub fn is_emulator(&self) -> bool {
        self.port == "emulator"
    }

    /// Driver settings for a robot config's step and turn.
    pub fn driver_settings(&self, robot: &RobotConfig) -> crate::create2::DriverSettings {
        use std::time::Duration;
        crate::create2::DriverSettings {
            step_mm: robot.step_m as f64 * 1000.0,
            turn_rad: (robot.turn_deg as f64).to_radians(),
            speed_mm_s: self.speed_mm_s,
            turn_speed_mm_s: self.turn_speed_mm_s,
            min_speed_mm_s: self.min_speed_mm_s,
            accel_mm_s2: self.accel_mm_s2,
            backoff_mm: self.backoff_m * 1000.0,
            frame_timeout: Duration::from_millis(self.frame_timeout_ms),
            connect_timeout: Duration::from_millis(self.connect_timeout_ms),
            reconnect_attempts: self.reconnect_attempts,
            reconnect_backoff: Duration::from_millis(self.reconnect_backoff_ms),
            action_timeout: Duration::from_secs_f64(self.action_timeout_s),
            geometry: crate::create2::Geometry::scaled(self.distance_scale, self.turn_scale),
        }
    }
}

/// The robot body and its discrete moves (paper: θ = 30°, x = 40 cm).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Radius of the robot's disc, metres.
    pub radius_m: f32,
    /// Length of one forward step, metres.
    pub step_m: f32,
    /// Rotation of one left or right turn, degrees.
    pub turn_deg: f32,
    /// Actuation noise: standard deviation as a fraction of the step and turn, truncated at ±2σ
    /// (0 disables; the paper's code used up to 0.2 of the move).
    #[serde(default)]
    pub noise: f32,
}

/// The RGB camera on the robot.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Height of the optical centre above the floor, metres.
    pub height_m: f32,
    /// Elevation from the horizontal, degrees (negative looks down).
    pub pitch_deg: f32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f32,
    /// Frame width in pixels delivered by the camera (resized to the models' input size).
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Where frames come from on the robot (`[camera.source]`); the simulator by default.
    #[serde(default)]
    pub source: crate::camera::CameraSource,
}

/// The simulated world: a named building or a map, not both.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(from = "SimToml")]
pub struct SimConfig {
    /// A named building (`test`, `val`, `train-video-0`, ...), used unless `map` is set.
    pub building: String,
    /// A ROS map_server YAML file to load instead of a named building.
    pub map: Option<PathBuf>,
    /// How the simulator's camera draws it: `plain` (the default), `heldout` (the look that
    /// tests domain randomisation) or `sample:N` (a training look); the simulator checks it.
    pub style: String,
    /// Whether the file set `building` (its default is `test`): with `map` too, it is refused.
    #[serde(skip)]
    building_set: bool,
}

/// `[sim]` as written, to tell a `building` the file set from the default.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SimToml {
    building: Option<String>,
    map: Option<PathBuf>,
    style: Option<String>,
}

impl From<SimToml> for SimConfig {
    fn from(t: SimToml) -> SimConfig {
        SimConfig {
            building_set: t.building.is_some(),
            building: t.building.unwrap_or_else(|| SimConfig::default().building),
            map: t.map,
            style: t.style.unwrap_or_else(|| SimConfig::default().style),
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            building: "test".into(),
            map: None,
            style: "plain".into(),
            building_set: false,
        }
    }
}

/// How z is chosen each subroutine period.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZMode {
    /// Sample z from the affordance model's softmax (the paper's method).
    Affordance,
    /// Sample z uniformly (ablation).
    Uniform,
    /// Always the given subroutine (ablation, consistency studies).
    Fixed(usize),
}

/// How an action is taken from π's logits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionMode {
    Sample,
    Argmax,
}

/// The previous action π is shown after a move. Its training clips show it the walker's
/// moves, and a walker is never blocked; a robot is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PrevAction {
    /// The action π chose, whatever happened (the paper's code).
    #[default]
    Chosen,
    /// The move that happened: a forward step that collided reads "stay" (in the simulator it
    /// moved nothing; a Create 2 backs off about 5 cm, and "stay" is the nearest move π knows).
    Happened,
}

/// The subroutine executor.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentConfig {
    /// Folder holding `inverse.onnx`, `affordance.onnx`, `subroutine.onnx`.
    pub models: PathBuf,
    pub z: ZMode,
    pub action: ActionMode,
    /// What π is shown as its previous action after a collision (`chosen`, the paper's, or
    /// `happened`).
    #[serde(default)]
    pub prev_action: PrevAction,
    /// Steps per episode for `vmsr explore`.
    pub steps: u32,
    /// Seed for z and action sampling and the start pose.
    pub seed: u64,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            models: "models".into(),
            z: ZMode::Affordance,
            action: ActionMode::Sample,
            prev_action: PrevAction::Chosen,
            steps: 408,
            seed: 0,
        }
    }
}

impl Config {
    /// Reads, parses and validates a config file, and resolves its relative paths against the
    /// folder it is in ([`Config::folder_of`]).
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        // Bounded, regular files only: a FIFO or /dev/zero as a config is refused, not read.
        let text = crate::input::read_text(path, crate::input::TEXT_LIMIT, "a config")?;
        let mut config = Config::parse(&text, path)?;
        config.resolve_paths(&Config::folder_of(path), path)?;
        Ok(config)
    }

    /// The folder a config file's relative paths are read from: the folder of the file itself,
    /// symbolic links followed (a config linked into `/etc` still finds the models it ships
    /// beside), as an absolute path; the folder as named if the file cannot be resolved.
    pub fn folder_of(path: &Path) -> PathBuf {
        let named = || match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::canonicalize(path)
            .ok()
            .and_then(|real| real.parent().map(Path::to_path_buf))
            .unwrap_or_else(named)
    }

    /// Makes every relative path the config names relative to `folder` (absolute ones are
    /// kept): `[agent] models`, `[sim] map`, the camera source's folder, device, or program
    /// when it is a path (a bare name is looked up on `PATH`), and `[create2] port` (but for
    /// "emulator"). `path` is the config file, for messages.
    pub fn resolve_paths(&mut self, folder: &Path, path: &Path) -> Result<(), ConfigError> {
        use crate::camera::CameraSource;
        resolve(folder, &mut self.agent.models);
        if let Some(map) = &mut self.sim.map {
            resolve(folder, map);
        }
        match &mut self.camera.source {
            CameraSource::Folder { path, .. } => resolve(folder, path),
            CameraSource::V4l2 { device, .. } => resolve(folder, device),
            CameraSource::Command { program, .. } if program.contains('/') => {
                *program = resolved_string(folder, program, path, "camera.source.program")?;
            }
            _ => {}
        }
        if let Some(k) = self.create2.as_mut().filter(|k| !k.is_emulator()) {
            k.port = resolved_string(folder, &k.port, path, "create2.port")?;
        }
        Ok(())
    }

    /// Parses and validates config text; `path` is only used in messages, and relative paths
    /// are kept as written (see [`Config::load`]).
    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        // A byte-order mark (Windows editors write one) is not part of the text.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            message: bounded_message(&e.to_string()),
        })?;
        config
            .validate(path)
            .map_err(|e| with_written_value(e, text))?;
        Ok(config)
    }

    /// Range checks; the error names the offending key.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let check = |ok: bool, key: &'static str, value: f64, expected: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(ConfigError::Range {
                    path: path.to_owned(),
                    key,
                    value: value.to_string(),
                    expected,
                })
            }
        };
        let r = &self.robot;
        check(
            r.radius_m > 0.01 && r.radius_m <= 1.0,
            "robot.radius_m",
            r.radius_m.into(),
            "expected 0.01 < radius <= 1.0 m",
        )?;
        check(
            r.step_m > 0.0 && r.step_m <= 2.0,
            "robot.step_m",
            r.step_m.into(),
            "expected 0 < step <= 2.0 m",
        )?;
        check(
            r.turn_deg > 0.0 && r.turn_deg <= 180.0,
            "robot.turn_deg",
            r.turn_deg.into(),
            "expected 0 < turn <= 180 degrees",
        )?;
        check(
            (0.0..=0.5).contains(&r.noise),
            "robot.noise",
            r.noise.into(),
            "expected a fraction in [0, 0.5]",
        )?;
        let c = &self.camera;
        check(
            c.height_m > 0.0 && c.height_m <= 3.0,
            "camera.height_m",
            c.height_m.into(),
            "expected 0 < height <= 3 m",
        )?;
        check(
            (-80.0..=80.0).contains(&c.pitch_deg),
            "camera.pitch_deg",
            c.pitch_deg.into(),
            "expected -80 <= pitch <= 80 degrees",
        )?;
        check(
            c.hfov_deg >= 10.0 && c.hfov_deg <= 170.0,
            "camera.hfov_deg",
            c.hfov_deg.into(),
            "expected 10 <= fov <= 170 degrees",
        )?;
        check(
            (8..=4096).contains(&c.width),
            "camera.width",
            c.width.into(),
            "expected 8..=4096 pixels",
        )?;
        check(
            (8..=4096).contains(&c.height),
            "camera.height",
            c.height.into(),
            "expected 8..=4096 pixels",
        )?;
        check(
            (1..=MAX_STEPS).contains(&self.agent.steps),
            "agent.steps",
            self.agent.steps.into(),
            "expected 1..=1000000 steps",
        )?;
        let not_used = |key: &'static str, why: &'static str| {
            Err(ConfigError::NotUsed {
                path: path.to_owned(),
                key,
                why,
            })
        };
        if self.sim.building_set && self.sim.map.is_some() {
            return Err(ConfigError::Conflict {
                path: path.to_owned(),
                first: "sim.building",
                second: "sim.map",
                why:
                    "a map replaces the named building, so one of them would be ignored (keep one)",
            });
        }
        // Keys another backend reads are refused, not ignored: a robot camera named in a
        // simulator config would otherwise silently be replaced by the renderer.
        if self.backend == Backend::Sim {
            if !matches!(c.source, crate::camera::CameraSource::Sim {}) {
                return not_used(
                    "camera.source",
                    "backend = \"sim\" renders its own frames; a camera source is read only with backend = \"create2\" (remove it, or set kind = \"sim\")",
                );
            }
            if self.create2.is_some() {
                return not_used(
                    "create2",
                    "backend = \"sim\" has no serial port; the [create2] section is read only with backend = \"create2\"",
                );
            }
        }
        if let Some(k) = self.create2.as_ref().filter(|k| !k.is_emulator()) {
            if k.time_scale != 1.0 {
                return not_used(
                    "create2.time_scale",
                    "only the emulator (port = \"emulator\") runs faster than real time; a real robot does not",
                );
            }
        }
        if let Err(e) = c.source.validate() {
            return Err(ConfigError::Parse {
                path: path.to_owned(),
                message: e.to_string(),
            });
        }
        if let Some(k) = &self.create2 {
            if k.port.trim().is_empty() {
                return Err(ConfigError::Range {
                    path: path.to_owned(),
                    key: "create2.port",
                    value: format!("{:?}", k.port),
                    expected: "expected a serial port such as /dev/ttyUSB0, or \"emulator\"",
                });
            }
            check(
                k.baud == crate::create2::STREAM_BAUD,
                "create2.baud",
                k.baud.into(),
                "expected 115200: the sensor stream (37 bytes every 15 ms) does not fit a slower \
                 line; a robot left at 19200 returns to 115200 when its battery is taken out",
            )?;
            check(
                k.speed_mm_s > 0.0 && k.speed_mm_s <= 500.0,
                "create2.speed_mm_s",
                k.speed_mm_s,
                "expected 0 < speed <= 500 mm/s",
            )?;
            check(
                k.turn_speed_mm_s > 0.0 && k.turn_speed_mm_s <= 500.0,
                "create2.turn_speed_mm_s",
                k.turn_speed_mm_s,
                "expected 0 < speed <= 500 mm/s",
            )?;
            check(
                k.min_speed_mm_s > 0.0 && k.min_speed_mm_s <= k.speed_mm_s.min(k.turn_speed_mm_s),
                "create2.min_speed_mm_s",
                k.min_speed_mm_s,
                "expected 0 < min speed <= both cruise speeds",
            )?;
            check(
                k.accel_mm_s2 >= 50.0 && k.accel_mm_s2 <= 5000.0,
                "create2.accel_mm_s2",
                k.accel_mm_s2,
                "expected 50..=5000 mm/s²",
            )?;
            check(
                (0.0..=0.3).contains(&k.backoff_m),
                "create2.backoff_m",
                k.backoff_m,
                "expected 0..=0.3 m",
            )?;
            check(
                (20..=2000).contains(&k.frame_timeout_ms),
                "create2.frame_timeout_ms",
                k.frame_timeout_ms as f64,
                "expected 20..=2000 ms (frames come every 15 ms)",
            )?;
            check(
                (100..=10_000).contains(&k.connect_timeout_ms),
                "create2.connect_timeout_ms",
                k.connect_timeout_ms as f64,
                "expected 100..=10000 ms",
            )?;
            check(
                k.reconnect_attempts <= 100,
                "create2.reconnect_attempts",
                k.reconnect_attempts.into(),
                "expected 0..=100",
            )?;
            check(
                (1..=10_000).contains(&k.reconnect_backoff_ms),
                "create2.reconnect_backoff_ms",
                k.reconnect_backoff_ms as f64,
                "expected 1..=10000 ms",
            )?;
            check(
                k.action_timeout_s > 0.0 && k.action_timeout_s <= 120.0,
                "create2.action_timeout_s",
                k.action_timeout_s,
                "expected 0 < timeout <= 120 s",
            )?;
            check(
                k.time_scale >= 0.1 && k.time_scale <= 100.0,
                "create2.time_scale",
                k.time_scale,
                "expected 0.1..=100",
            )?;
            check(
                (0.0..=100.0).contains(&k.min_battery_percent),
                "create2.min_battery_percent",
                k.min_battery_percent,
                "expected a percentage of the battery's capacity in 0..=100 (0: never stop for \
                 the battery)",
            )?;
            for (key, v) in [
                ("create2.distance_scale", k.distance_scale),
                ("create2.turn_scale", k.turn_scale),
            ] {
                check(
                    SCALE_RANGE.contains(&v),
                    key,
                    v,
                    "expected a calibration factor in 0.5..=2 (1: uncalibrated)",
                )?;
            }
        } else if self.backend == Backend::Create2 {
            return Err(ConfigError::Range {
                path: path.to_owned(),
                key: "create2",
                value: "missing".into(),
                expected: "backend = \"create2\" needs a [create2] section with at least `port`",
            });
        }
        Ok(())
    }
}

/// `folder/p` for a relative `p`; leading `..` steps are taken out of an absolute, resolved
/// `folder` (whose parent is its real parent), so messages name `/robot/models`, not
/// `/robot/firmware_config/../models`.
fn resolve(folder: &Path, p: &mut PathBuf) {
    use std::path::Component;
    if p.is_absolute() || p.as_os_str().is_empty() {
        return;
    }
    let mut base = folder.to_path_buf();
    let mut rest = p.components().peekable();
    while let Some(c) = rest.peek() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if base.is_absolute() && base.parent().is_some() => {
                base.pop();
            }
            _ => break,
        }
        rest.next();
    }
    let rest: PathBuf = rest.collect();
    *p = if rest.as_os_str().is_empty() {
        base
    } else {
        base.join(rest)
    };
}

/// [`resolve`] for a path kept as a string (a serial port, a program): refused, naming the
/// key, if the resolved path is not UTF-8.
fn resolved_string(
    folder: &Path,
    value: &str,
    path: &Path,
    key: &'static str,
) -> Result<String, ConfigError> {
    let mut p = PathBuf::from(value);
    resolve(folder, &mut p);
    p.into_os_string()
        .into_string()
        .map_err(|p| ConfigError::Parse {
            path: path.to_owned(),
            message: format!(
                "key `{key}`: {value} read from the config's folder is {}, which is not UTF-8",
                Path::new(&p).display()
            ),
        })
}

/// Characters of one line of a parse message that are kept: toml repeats the offending line,
/// which may be megabytes long.
const MESSAGE_LINE_CHARS: usize = 200;

/// toml's message with every line cut to [`MESSAGE_LINE_CHARS`] characters (`…` marks a cut).
fn bounded_message(message: &str) -> String {
    message
        .trim_end()
        .lines()
        .map(|line| match line.char_indices().nth(MESSAGE_LINE_CHARS) {
            Some((k, _)) => format!("{}…", &line[..k]),
            None => line.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A range error on a float that became infinite as an f32 shows the value as written: `1e39`
/// is read as f32 infinity, and `inf` in the message would not be what the file says.
fn with_written_value(e: ConfigError, text: &str) -> ConfigError {
    let ConfigError::Range {
        path,
        key,
        value,
        expected,
    } = e
    else {
        return e;
    };
    let written = (value == "inf" || value == "-inf")
        .then(|| toml::from_str::<toml::Table>(text).ok())
        .flatten()
        .and_then(|table| {
            let mut parts = key.split('.');
            let mut item = table.get(parts.next()?)?;
            for part in parts {
                item = item.get(part)?;
            }
            item.as_float().filter(|v| v.is_finite())
        });
    let value = match written {
        Some(v) => format!("{v:e} (beyond the f32 range, |x| <= 3.4e38)"),
        None => value,
    };
    ConfigError::Range {
        path,
        key,
        value,
        expected,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
backend = "sim"
[robot]
radius_m = 0.18
step_m = 0.4
turn_deg = 30
[camera]
height_m = 1.2
pitch_deg = -15
hfov_deg = 60
width = 80
height = 60
"#;

    #[test]
    fn shipped_sim_config_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../firmware_config/sim.toml");
        Config::load(&path).unwrap();
    }

    #[test]
    fn shipped_configs_name_the_shipped_models_from_their_own_folder() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let models = std::fs::canonicalize(repo.join("models")).unwrap();
        for name in ["sim.toml", "create2.toml", "hil.toml"] {
            let c = Config::load(&repo.join("firmware_config").join(name)).unwrap();
            assert_eq!(c.agent.models, models, "{name}");
        }
    }

    #[test]
    fn shipped_create2_and_hil_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../firmware_config");
        let robot = Config::load(&dir.join("create2.toml")).unwrap();
        assert_eq!(robot.backend, Backend::Create2);
        let k = robot.create2.as_ref().unwrap();
        assert!(!k.is_emulator());
        assert_eq!(robot.camera.source.kind(), "command");
        let hil = Config::load(&dir.join("hil.toml")).unwrap();
        assert!(hil.create2.as_ref().unwrap().is_emulator());
    }

    #[test]
    fn create2_keys_are_checked_by_name() {
        let robot = GOOD.replace("backend = \"sim\"", "backend = \"create2\"");
        let base = format!("{robot}\n[create2]\nport = \"/dev/ttyUSB0\"\n");
        Config::parse(&base, Path::new("x.toml")).unwrap();
        // The same section in a simulator config is refused, not ignored.
        let e = Config::parse(
            &format!("{GOOD}\n[create2]\nport = \"/dev/ttyUSB0\"\n"),
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("`create2`") && e.contains("backend = \"sim\""),
            "{e}"
        );
        for (bad, key) in [
            ("speed_mm_s = 900", "create2.speed_mm_s"),
            ("frame_timeout_ms = 5", "create2.frame_timeout_ms"),
            ("baud = 9999", "create2.baud"),
            ("wheel_base = 3", "wheel_base"),
        ] {
            let e = Config::parse(&format!("{base}{bad}\n"), Path::new("x.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{bad}: {e}");
        }
        let no_port = format!("{robot}\n[create2]\nbaud = 115200\n");
        let e = Config::parse(&no_port, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("create2.port"), "{e}");
        let missing = GOOD.replace("backend = \"sim\"", "backend = \"create2\"");
        let e = Config::parse(&missing, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("[create2]"), "{e}");
    }

    #[test]
    fn min_battery_percent_defaults_to_15_and_is_a_percentage() {
        let robot = GOOD.replace("backend = \"sim\"", "backend = \"create2\"");
        let base = format!("{robot}\n[create2]\nport = \"/dev/ttyUSB0\"\n");
        let c = Config::parse(&base, Path::new("x.toml")).unwrap();
        let k = c.create2.as_ref().unwrap();
        assert_eq!(k.min_battery_percent, DEFAULT_MIN_BATTERY_PERCENT);
        assert_eq!(k.min_battery_percent, 15.0);
        for ok in ["0", "0.0", "12.5", "100"] {
            let text = format!("{base}min_battery_percent = {ok}\n");
            Config::parse(&text, Path::new("x.toml")).unwrap();
        }
        for bad in ["-1", "100.5", "nan", "1000"] {
            let text = format!("{base}min_battery_percent = {bad}\n");
            let e = Config::parse(&text, Path::new("x.toml"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("create2.min_battery_percent") && e.contains("0..=100"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn good_config_parses_with_defaults() {
        let c = Config::parse(GOOD, Path::new("x.toml")).unwrap();
        assert_eq!(c.agent.steps, 408);
        assert_eq!(c.sim.building, "test");
    }

    #[test]
    fn unknown_key_is_named() {
        let text = GOOD.replace("turn_deg = 30", "turn_deg = 30\nwheel_size = 3");
        let e = Config::parse(&text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("wheel_size"), "{e}");
    }

    /// A fresh scratch folder, resolved (the temp folder may itself be a link).
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vmsr-config-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::canonicalize(&dir).unwrap()
    }

    fn write(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }

    #[test]
    fn relative_paths_are_read_from_the_configs_folder() {
        let dir = scratch("relative");
        let path = dir.join("firmware_config/c.toml");
        let text = format!(
            "{GOOD}[sim]\nmap = \"maps/floor.yaml\"\n[agent]\nmodels = \"../models\"\n\
             z = \"affordance\"\naction = \"sample\"\nsteps = 8\nseed = 0\n"
        );
        write(&path, &text);
        let c = Config::load(&path).unwrap();
        assert_eq!(c.agent.models, dir.join("models"));
        assert_eq!(
            c.sim.map.as_deref(),
            Some(dir.join("firmware_config/maps/floor.yaml").as_path())
        );
        // parse keeps them as written: it knows no folder.
        let c = Config::parse(&text, &path).unwrap();
        assert_eq!(c.agent.models, Path::new("../models"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn absolute_paths_are_kept_as_written() {
        let dir = scratch("absolute");
        let path = dir.join("c.toml");
        let text = format!(
            "{GOOD}[sim]\nmap = \"/srv/maps/floor.yaml\"\n[agent]\nmodels = \"/opt/vmsr/models\"\n\
             z = \"affordance\"\naction = \"sample\"\nsteps = 8\nseed = 0\n"
        );
        write(&path, &text);
        let c = Config::load(&path).unwrap();
        assert_eq!(c.agent.models, Path::new("/opt/vmsr/models"));
        assert_eq!(
            c.sim.map.as_deref(),
            Some(Path::new("/srv/maps/floor.yaml"))
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn camera_and_port_paths_resolve_but_names_and_the_emulator_do_not() {
        let dir = scratch("robot");
        let robot = GOOD.replace("backend = \"sim\"", "backend = \"create2\"");
        let config = |source: &str, port: &str| {
            let path = dir.join("etc/c.toml");
            write(
                &path,
                &format!("{robot}source = {source}\n[create2]\nport = \"{port}\"\n"),
            );
            Config::load(&path).unwrap()
        };
        let c = config("{ kind = \"folder\", path = \"./frames\" }", "tty0");
        assert_eq!(
            c.camera.source,
            crate::camera::CameraSource::Folder {
                path: dir.join("etc/frames"),
                looped: false
            }
        );
        assert_eq!(
            c.create2.unwrap().port,
            dir.join("etc/tty0").to_str().unwrap()
        );
        let program = |c: Config| match c.camera.source {
            crate::camera::CameraSource::Command { program, .. } => program,
            other => panic!("not a command source: {other:?}"),
        };
        let c = config(
            "{ kind = \"command\", program = \"bin/cam.sh\" }",
            "emulator",
        );
        assert_eq!(c.create2.as_ref().unwrap().port, "emulator");
        assert_eq!(program(c), dir.join("etc/bin/cam.sh").to_str().unwrap());
        // A bare name is looked up on PATH; an absolute port is kept.
        let c = config(
            "{ kind = \"command\", program = \"ffmpeg\" }",
            "/dev/ttyUSB0",
        );
        assert_eq!(c.create2.as_ref().unwrap().port, "/dev/ttyUSB0");
        assert_eq!(program(c), "ffmpeg");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_config_through_a_symlink_or_a_dot_path_reads_from_the_real_files_folder() {
        let dir = scratch("link");
        let real = dir.join("opt/vmsr/firmware_config/c.toml");
        write(
            &real,
            &format!(
                "{GOOD}[agent]\nmodels = \"../models\"\nz = \"affordance\"\n\
                 action = \"sample\"\nsteps = 8\nseed = 0\n"
            ),
        );
        let link = dir.join("etc/vmsr.toml");
        std::fs::create_dir_all(link.parent().unwrap()).unwrap();
        std::os::unix::fs::symlink(&real, &link).unwrap();
        let models = dir.join("opt/vmsr/models");
        assert_eq!(Config::load(&link).unwrap().agent.models, models);
        // `.` and `..` in the config's own path change nothing.
        let dotted = dir.join("etc/./../opt/vmsr/./firmware_config/c.toml");
        assert_eq!(Config::load(&dotted).unwrap().agent.models, models);
        // A config named relative to the working directory (tests run in the crate's folder).
        let here = std::fs::canonicalize(env!("CARGO_MANIFEST_DIR")).unwrap();
        assert_eq!(Config::folder_of(Path::new("./Cargo.toml")), here);
        assert_eq!(Config::folder_of(Path::new("Cargo.toml")), here);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_missing_resolved_path_is_the_one_named() {
        // Nothing is checked for being there at load (`--models` may replace the folder);
        // the command that reads a path names it as resolved, so the path the config holds
        // is that resolved one.
        let dir = scratch("missing");
        let path = dir.join("conf/c.toml");
        write(
            &path,
            &format!(
                "{GOOD}[agent]\nmodels = \"models\"\nz = \"affordance\"\n\
                 action = \"sample\"\nsteps = 8\nseed = 0\n"
            ),
        );
        let c = Config::load(&path).unwrap();
        assert_eq!(c.agent.models, dir.join("conf/models"));
        assert!(!c.agent.models.exists());
        // A config that is itself missing (a dangling link) is named as given.
        let link = dir.join("gone.toml");
        std::os::unix::fs::symlink(dir.join("nowhere.toml"), &link).unwrap();
        let e = Config::load(&link).unwrap_err().to_string();
        assert!(e.contains("gone.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn leading_parent_steps_leave_a_resolved_folder() {
        let mut p = PathBuf::from("../../models");
        resolve(Path::new("/a/b/c"), &mut p);
        assert_eq!(p, Path::new("/a/models"));
        let mut p = PathBuf::from("..");
        resolve(Path::new("/a/b"), &mut p);
        assert_eq!(p, Path::new("/a"));
        // Inside the path, `..` is kept (it may follow a link); at the root it stays put.
        let mut p = PathBuf::from("m/../n");
        resolve(Path::new("/a"), &mut p);
        assert_eq!(p, Path::new("/a/m/../n"));
        let mut p = PathBuf::from("../x");
        resolve(Path::new("/"), &mut p);
        assert_eq!(p, Path::new("/../x"));
        // A folder that is not absolute keeps every step.
        let mut p = PathBuf::from("../x");
        resolve(Path::new("conf"), &mut p);
        assert_eq!(p, Path::new("conf/../x"));
    }

    #[test]
    fn out_of_range_value_is_named() {
        let text = GOOD.replace("radius_m = 0.18", "radius_m = -1");
        let e = Config::parse(&text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("robot.radius_m"), "{e}");
    }
}
