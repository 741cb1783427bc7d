//! Runs an [`EmulatedRobot`] behind a pseudo-terminal, so a driver opens a path and talks to
//! it exactly as to the robot's USB serial cable.
//!
//! The emulator keeps the slave end open itself, so the master never reads EIO between two
//! clients; it polls the master with a short timeout, advances emulated time by real elapsed
//! time times `time_scale`, and writes without blocking: output a full pty cannot take is
//! dropped and counted (a UART with nobody reading loses bytes too). An optional `link` is a
//! symlink to the slave, replaced atomically and re-pointed after a hang-up.

use super::faults::{ByteFaultCounts, Faults};
use super::robot::{EmulatedRobot, RobotCounters};
use crate::robot::PoseHandle;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serialport::{SerialPort, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use vmsr_runtime::create2::odometry::Geometry;
use vmsr_runtime::create2::packet::OiMode;
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;

/// How long one loop waits for input: the emulated clock's granularity in real time.
const POLL: Duration = Duration::from_millis(1);
/// How long one loop keeps trying to write before dropping the rest.
const WRITE_PATIENCE: Duration = Duration::from_millis(2);
/// Longest real gap integrated at once (a stalled thread must not teleport the robot).
const MAX_REAL_STEP: Duration = Duration::from_millis(100);

/// What the emulator could not set up.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    #[error("cannot open a pseudo-terminal pair: {0}")]
    Pty(#[from] serialport::Error),
    #[error("cannot make the pseudo-terminal non-blocking: {0}")]
    NonBlocking(std::io::Error),
    #[error("cannot point the link {} at {}: {source}", link.display(), target.display())]
    Link {
        link: PathBuf,
        target: PathBuf,
        source: std::io::Error,
    },
    /// The link path holds something the emulator did not make: it is never replaced.
    #[error("link {}: {what} is already there; only a symlink to a pseudo-terminal (an earlier emulator's, /dev/pts/N) or a dangling symlink is replaced: remove it or choose another path", link.display())]
    LinkOccupied { link: PathBuf, what: String },
    #[error("the start pose ({x:.3}, {y:.3}) m is not free for a disc of radius {radius_m} m in building `{building}`")]
    StartNotFree {
        x: f32,
        y: f32,
        radius_m: f32,
        building: String,
    },
    #[error("time scale {0} must be a positive finite number")]
    TimeScale(f64),
    #[error("battery charge {0} % must be a percentage of the capacity in 0..=100")]
    BatteryPercent(f64),
    #[error("cannot start the emulator thread: {0}")]
    Thread(std::io::Error),
}

/// The battery charge a powered-on emulator starts with, percent of the capacity.
pub const DEFAULT_BATTERY_PERCENT: f64 = 90.0;

/// How to run the emulator.
#[derive(Clone, Debug, PartialEq)]
pub struct EmulatorOptions {
    /// Where the robot is at power-on (must be free in the building).
    pub start: Pose,
    /// The body's disc radius, metres.
    pub radius_m: f32,
    /// Emulated seconds per real second (> 1 runs faster than life, for tests).
    pub time_scale: f64,
    /// A symlink to keep pointing at the current pseudo-terminal.
    pub link: Option<PathBuf>,
    /// Seeds the byte faults.
    pub seed: u64,
    /// Encoder counts at power-on (left, right); a real robot's are wherever they wrapped to.
    pub encoders: (i16, i16),
    /// Battery charge at power-on, percent of the capacity (a nearly flat battery: tests of a
    /// run's low-battery stop).
    pub battery_percent: f64,
}

impl EmulatorOptions {
    /// A Create 2 (radius 0.17 m) at `start`, real time, no link, seed 0.
    pub fn new(start: Pose) -> EmulatorOptions {
        EmulatorOptions {
            start,
            radius_m: 0.17,
            time_scale: 1.0,
            link: None,
            seed: 0,
            encoders: (0, 0),
            battery_percent: DEFAULT_BATTERY_PERCENT,
        }
    }
}

/// What the emulator has done so far.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EmulatorStats {
    /// Stream frames produced (before byte faults or silence).
    pub frames_sent: u64,
    pub bytes_in: u64,
    /// Bytes written to the pseudo-terminal.
    pub bytes_out: u64,
    /// Output the pseudo-terminal would not take (nobody reading), dropped.
    pub bytes_unwritten: u64,
    /// Output discarded while the silence switch was on.
    pub bytes_silenced: u64,
    pub robot: RobotCounters,
    pub byte_faults: ByteFaultCounts,
    pub mode: Option<OiMode>,
    /// Wheel speeds being driven, mm/s (left, right).
    pub wheel_speeds_mm_s: (f64, f64),
    /// Encoder counts (left, right).
    pub encoders: (i16, i16),
    pub hang_ups: u64,
    pub emulated_s: f64,
    /// The slave path clients open now.
    pub pty: PathBuf,
}

/// One pseudo-terminal: the master we serve and the slave we hold open.
struct Pty {
    master: TTYPort,
    _slave: TTYPort,
    path: PathBuf,
}

fn open_pty() -> Result<Pty, EmulatorError> {
    let (mut master, slave) = TTYPort::pair()?;
    master.set_timeout(POLL)?;
    set_nonblocking(&master).map_err(EmulatorError::NonBlocking)?;
    let path =
        slave
            .name()
            .map(PathBuf::from)
            .ok_or(EmulatorError::Pty(serialport::Error::new(
                serialport::ErrorKind::Unknown,
                "the pseudo-terminal has no slave path",
            )))?;
    Ok(Pty {
        master,
        _slave: slave,
        path,
    })
}

/// A write that would block returns at once, so a full pty can never stall the emulator.
fn set_nonblocking(port: &TTYPort) -> std::io::Result<()> {
    let fd = port.as_raw_fd();
    // SAFETY: fcntl on a file descriptor we own, with flag arguments only.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// What may stand at a link path before the emulator points it at its pty: nothing, a
/// dangling symlink (an emulator killed earlier) or a symlink to a pseudo-terminal's slave
/// (`/dev/pts/N`: an emulator's pty). Anything else (a file, a folder, a device such as
/// `/dev/null`, a link to any of them) belongs to someone.
pub fn check_link_path(link: &Path) -> Result<(), EmulatorError> {
    use std::os::unix::fs::FileTypeExt;
    let occupied = |what: String| EmulatorError::LinkOccupied {
        link: link.to_path_buf(),
        what,
    };
    let meta = match std::fs::symlink_metadata(link) {
        Ok(meta) => meta,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(()),
        Err(source) => {
            return Err(EmulatorError::Link {
                link: link.to_path_buf(),
                target: PathBuf::new(),
                source,
            })
        }
    };
    let kind = meta.file_type();
    if kind.is_symlink() {
        return match std::fs::metadata(link) {
            Err(_) => Ok(()),
            Ok(t) if t.file_type().is_char_device() => match std::fs::canonicalize(link) {
                Ok(target) if is_pty_slave(&target) => Ok(()),
                Ok(target) => Err(occupied(format!(
                    "a symlink to the device {}, which is not a pseudo-terminal,",
                    target.display()
                ))),
                Err(_) => Err(occupied(
                    "a symlink to a device that is not a pseudo-terminal".into(),
                )),
            },
            Ok(t) if t.is_dir() => Err(occupied("a symlink to a folder".into())),
            Ok(t) if t.is_file() => Err(occupied("a symlink to a file".into())),
            Ok(_) => Err(occupied(
                "a symlink to a socket, FIFO or block device".into(),
            )),
        };
    }
    Err(occupied(
        if kind.is_file() {
            "a regular file"
        } else if kind.is_dir() {
            "a folder"
        } else if kind.is_char_device() {
            "a character device"
        } else {
            "a socket, FIFO or block device"
        }
        .into(),
    ))
}

/// True for a pseudo-terminal's slave as the emulator opens them: `/dev/pts/N` on Linux,
/// `/dev/ttysNNN` on macOS and the BSDs.
fn is_pty_slave(path: &Path) -> bool {
    let in_pts = path.parent() == Some(Path::new("/dev/pts"));
    let bsd = path.parent() == Some(Path::new("/dev"))
        && path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("ttys"));
    in_pts || bsd
}

/// Points `link` at `target` atomically: a temporary symlink renamed over it, after
/// [`check_link_path`] said the path holds nothing of anyone else's.
pub fn replace_link(link: &Path, target: &Path) -> Result<(), EmulatorError> {
    check_link_path(link)?;
    let err = |source| EmulatorError::Link {
        link: link.to_path_buf(),
        target: target.to_path_buf(),
        source,
    };
    let name = link
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "link".into());
    let tmp = link.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    // A leftover temporary link of this process id is ours; anything else there is not.
    if std::fs::symlink_metadata(&tmp).is_ok_and(|m| m.file_type().is_symlink()) {
        let _ = std::fs::remove_file(&tmp);
    }
    std::os::unix::fs::symlink(target, &tmp).map_err(err)?;
    std::fs::rename(&tmp, link).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })
}

/// A running emulator on its own thread. Stops on [`EmulatorHandle::shutdown`] or drop.
pub struct EmulatorHandle {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    shared: Arc<Mutex<EmulatorStats>>,
    pose: PoseHandle,
    faults: Faults,
    link: Option<PathBuf>,
}

impl EmulatorHandle {
    /// Opens a pseudo-terminal, points the link at it, and starts serving a robot powered on
    /// (mode Off) at `options.start`.
    pub fn spawn(
        building: Arc<Building>,
        options: EmulatorOptions,
    ) -> Result<EmulatorHandle, EmulatorError> {
        if !(options.time_scale.is_finite() && options.time_scale > 0.0) {
            return Err(EmulatorError::TimeScale(options.time_scale));
        }
        if !(0.0..=100.0).contains(&options.battery_percent) {
            return Err(EmulatorError::BatteryPercent(options.battery_percent));
        }
        let s = options.start;
        if !building.disc_is_free(s.x, s.y, options.radius_m) {
            return Err(EmulatorError::StartNotFree {
                x: s.x,
                y: s.y,
                radius_m: options.radius_m,
                building: building.name.clone(),
            });
        }
        let pty = open_pty()?;
        if let Some(link) = &options.link {
            replace_link(link, &pty.path)?;
        }
        let pose: PoseHandle = Arc::new(Mutex::new(s));
        let mut robot = EmulatedRobot::new(
            building,
            Arc::clone(&pose),
            s,
            options.radius_m,
            Geometry::default(),
        );
        robot.set_encoders(options.encoders);
        robot.set_battery_percent(options.battery_percent);
        let shared = Arc::new(Mutex::new(EmulatorStats {
            pty: pty.path.clone(),
            mode: Some(OiMode::Off),
            ..EmulatorStats::default()
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let faults = Faults::new();
        let runner = Runner {
            robot,
            pty,
            faults: faults.clone(),
            rng: ChaCha8Rng::seed_from_u64(options.seed),
            time_scale: options.time_scale,
            link: options.link.clone(),
            stats: EmulatorStats::default(),
            shared: Arc::clone(&shared),
            stop: Arc::clone(&stop),
        };
        let thread = std::thread::Builder::new()
            .name("create2-emulator".into())
            .spawn(move || runner.run())
            .map_err(EmulatorError::Thread)?;
        Ok(EmulatorHandle {
            stop,
            thread: Some(thread),
            shared,
            pose,
            faults,
            link: options.link,
        })
    }

    /// The path a client opens: the link if one was asked for, else the current slave.
    pub fn path(&self) -> PathBuf {
        match &self.link {
            Some(link) => link.clone(),
            None => self.stats().pty,
        }
    }

    /// The robot's true pose, for a simulated camera. The emulator writes it after every
    /// step; a pose written from outside is overwritten, not taken as a teleport.
    pub fn pose_handle(&self) -> PoseHandle {
        Arc::clone(&self.pose)
    }

    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    pub fn stats(&self) -> EmulatorStats {
        self.shared
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Stops the thread and closes the pseudo-terminal (the link is removed).
    pub fn shutdown(mut self) {
        self.stop_thread();
    }

    fn stop_thread(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

struct Runner {
    robot: EmulatedRobot,
    pty: Pty,
    faults: Faults,
    rng: ChaCha8Rng,
    time_scale: f64,
    link: Option<PathBuf>,
    stats: EmulatorStats,
    shared: Arc<Mutex<EmulatorStats>>,
    stop: Arc<AtomicBool>,
}

impl Runner {
    fn run(mut self) {
        let mut input = [0u8; 256];
        let mut out = Vec::with_capacity(4096);
        let mut wire = Vec::with_capacity(4096);
        let mut text = Vec::new();
        let mut last = Instant::now();
        while !self.stop.load(Ordering::Relaxed) {
            if self.faults.take_hang_up() {
                self.hang_up();
            }
            if self.faults.take_force_passive() {
                self.robot.force_passive();
            }
            self.robot.set_hazards(self.faults.hazards());
            self.robot.set_buttons(self.faults.buttons());
            self.robot
                .set_mode_off_by_one(self.faults.mode_off_by_one());
            self.faults.text_between_frames(&mut text);
            self.robot.set_interframe_text(&text);
            out.clear();
            match self.pty.master.read(&mut input) {
                Ok(n) => {
                    self.stats.bytes_in += n as u64;
                    for &b in &input[..n] {
                        self.robot.feed(b, &mut out);
                    }
                }
                // Timeouts and would-block are the usual idle case; EIO cannot happen while
                // we hold the slave, but an error must not spin the loop hot either.
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
                Err(_) => std::thread::sleep(POLL),
            }
            let now = Instant::now();
            let real = (now - last).min(MAX_REAL_STEP);
            last = now;
            self.robot
                .advance(real.as_secs_f64() * self.time_scale, &mut out);
            if self.faults.is_silent() {
                self.stats.bytes_silenced += out.len() as u64;
            } else if !out.is_empty() {
                wire.clear();
                self.faults
                    .mangle(&out, &mut self.rng, &mut wire, &mut self.stats.byte_faults);
                self.write(&wire);
            }
            self.publish();
        }
        if let Some(link) = &self.link {
            if std::fs::read_link(link).is_ok_and(|t| t == self.pty.path) {
                let _ = std::fs::remove_file(link);
            }
        }
    }

    /// Writes what the pty takes within [`WRITE_PATIENCE`]; the rest is dropped and counted.
    fn write(&mut self, bytes: &[u8]) {
        let deadline = Instant::now() + WRITE_PATIENCE;
        let mut at = 0;
        while at < bytes.len() && Instant::now() < deadline {
            match self.pty.master.write(&bytes[at..]) {
                Ok(n) => at += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        self.stats.bytes_out += at as u64;
        self.stats.bytes_unwritten += (bytes.len() - at) as u64;
    }

    /// Closes this pty (clients see a hang-up) and serves a fresh one. If no new pty can be
    /// opened the old one stays, so the emulator never ends up with nothing to serve.
    fn hang_up(&mut self) {
        let Ok(fresh) = open_pty() else { return };
        // The old pair closes here: its clients read a hang-up.
        self.pty = fresh;
        if let Some(link) = &self.link {
            let _ = replace_link(link, &self.pty.path);
        }
        self.robot.reset_link();
        self.stats.hang_ups += 1;
    }

    fn publish(&mut self) {
        let s = &mut self.stats;
        s.robot = self.robot.counters();
        s.frames_sent = s.robot.frames;
        s.mode = Some(self.robot.mode());
        s.wheel_speeds_mm_s = self.robot.wheel_speeds();
        s.encoders = self.robot.encoders();
        s.emulated_s = self.robot.time_s();
        s.pty.clone_from(&self.pty.path);
        self.shared
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone_from(s);
    }
}
