//! `vmsr create2 emulate`: an emulated Create 2 on a pseudo-terminal, for drivers and clients
//! to be tested without a robot. Runs until SIGINT or SIGTERM, then closes the pty and removes
//! the link (a SIGKILL leaves the link dangling; the next run replaces it). A signal is how it
//! is meant to end, so it exits 0 then, not 130 or 143 as the commands that drive do. `--link` replaces
//! only a dangling symlink or one to a terminal, never a file or folder of someone else's.
//!
//! The fault switches of `vmsr_sim::emulator::Faults` are options: byte faults as
//! probabilities, conditions and triggers at an emulated time (seconds since start).

use anyhow::Context;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use vmsr_runtime::pose::Pose;
use vmsr_sim::emulator::{EmulatorHandle, EmulatorOptions};
use vmsr_sim::robot::{random_free_pose, read_pose};
use vmsr_sim::splits;
use vmsr_sim::Building;

#[derive(clap::Args)]
pub struct Args {
    /// A named building (see `vmsr sim list`); default `test`.
    #[arg(long, conflicts_with = "map")]
    pub building: Option<String>,
    /// A ROS map (.yaml) to drive in instead of a named building.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// A symlink to keep pointing at the pseudo-terminal (re-pointed after a hang-up).
    #[arg(long)]
    pub link: Option<PathBuf>,
    /// Emulated seconds per real second, in (0, 1000].
    #[arg(long, default_value_t = 1.0, value_parser = time_scale, allow_negative_numbers = true)]
    pub time_scale: f64,
    /// Seeds the random start pose and the byte faults.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    /// Start pose `X,Y,HEADING` (metres, metres, degrees counter-clockwise from east);
    /// default: a random free pose from the seed.
    #[arg(long, allow_hyphen_values = true, value_parser = start_pose)]
    pub start: Option<Pose>,
    /// The body's disc radius, metres, in [0.05, 1].
    #[arg(long, default_value_t = 0.17, value_parser = radius, allow_negative_numbers = true)]
    pub radius: f32,
    /// Seconds between status lines on stderr (0: none).
    #[arg(long, default_value_t = 5.0, value_parser = status_seconds, allow_negative_numbers = true)]
    pub status_every: f64,
    /// Battery charge at power-on, percent of the capacity, in [0, 100]; it drains as the
    /// wheels draw current (a low value tests a run's low-battery stop).
    #[arg(long, value_name = "P", default_value_t = vmsr_sim::emulator::pty::DEFAULT_BATTERY_PERCENT,
          value_parser = battery_percent, allow_negative_numbers = true)]
    pub battery_percent: f64,
    #[command(flatten)]
    pub faults: FaultArgs,
}

/// The fault switches. Probabilities are in [0, 1]; times S are emulated seconds since start
/// (0: from the start), in [0, 86400]; byte faults act on what the robot sends.
#[derive(clap::Args, Debug, Default)]
#[command(next_help_heading = "Faults")]
pub struct FaultArgs {
    /// Each byte the robot sends is lost with this probability.
    #[arg(long, value_name = "P", value_parser = probability, allow_negative_numbers = true)]
    pub drop: Option<f64>,
    /// Each byte the robot sends goes out twice with this probability.
    #[arg(long, value_name = "P", value_parser = probability, allow_negative_numbers = true)]
    pub duplicate: Option<f64>,
    /// Each byte the robot sends has one bit flipped with this probability.
    #[arg(long, value_name = "P", value_parser = probability, allow_negative_numbers = true)]
    pub corrupt: Option<f64>,
    /// ASCII text sent before every stream frame, as firmware chatter (at most 128 bytes).
    #[arg(long, value_name = "TEXT", value_parser = chatter)]
    pub text: Option<String>,
    /// From S emulated seconds after start, send nothing (the robot still runs).
    #[arg(long, value_name = "S", value_parser = event_time, allow_negative_numbers = true)]
    pub silence_at: Option<f64>,
    /// End the silence after S more seconds (default: it never ends).
    #[arg(long, value_name = "S", requires = "silence_at", value_parser = duration, allow_negative_numbers = true)]
    pub silence_for: Option<f64>,
    /// At S emulated seconds, close the pseudo-terminal and serve a new one (an unplugged
    /// cable).
    #[arg(long, value_name = "S", value_parser = event_time, allow_negative_numbers = true)]
    pub hang_up_at: Option<f64>,
    /// At S emulated seconds, drop from Safe or Full to Passive (as on a charger).
    #[arg(long, value_name = "S", value_parser = event_time, allow_negative_numbers = true)]
    pub force_passive_at: Option<f64>,
    /// From S emulated seconds, the cliff sensors of `--cliff-sensors` report a cliff.
    #[arg(long, value_name = "S", value_parser = event_time, allow_negative_numbers = true)]
    pub cliff_at: Option<f64>,
    /// Which cliff sensors `--cliff-at` sets: a comma list of left, front-left, front-right,
    /// right (default: front-left,front-right).
    #[arg(long, value_name = "LIST", requires = "cliff_at", value_parser = cliff_sensors)]
    pub cliff_sensors: Option<[bool; 4]>,
    /// From S emulated seconds, a wheel reports dropped.
    #[arg(long, value_name = "S", value_parser = event_time, allow_negative_numbers = true)]
    pub wheel_drop_at: Option<f64>,
    /// Which wheel `--wheel-drop-at` drops.
    #[arg(
        long,
        value_name = "SIDE",
        requires = "wheel_drop_at",
        value_enum,
        default_value = "both"
    )]
    pub wheel_drop_side: WheelSide,
    /// At S emulated seconds, press the Clean button and hold it for half a second (a
    /// driver in Safe mode takes it as the operator's stop).
    #[arg(long, value_name = "S", value_parser = event_time, allow_negative_numbers = true)]
    pub press_clean_at: Option<f64>,
    /// Report the OI mode one too high in packet 35, as some 600-series firmware does.
    #[arg(long)]
    pub mode_off_by_one: bool,
}

/// Emulated seconds `--press-clean-at` holds the Clean button down.
const CLEAN_HELD_S: f64 = 0.5;

#[derive(Clone, Copy, Debug, Default, clap::ValueEnum)]
pub enum WheelSide {
    Left,
    Right,
    #[default]
    Both,
}

/// Longest `--text`: more than a frame's worth of chatter is no longer a fault of the link.
const MAX_TEXT: usize = 128;

fn finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("`{s}` is not a finite number"))
    }
}

fn battery_percent(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if (0.0..=100.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not a percentage in [0, 100]"))
    }
}

fn probability(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not a probability in [0, 1]"))
    }
}

fn event_time(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if (0.0..=86_400.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} s is not in [0, 86400]"))
    }
}

fn duration(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v > 0.0 && v <= 86_400.0 {
        Ok(v)
    } else {
        Err(format!("{v} s is not in (0, 86400]"))
    }
}

fn status_seconds(s: &str) -> Result<f64, String> {
    event_time(s)
}

fn time_scale(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v > 0.0 && v <= 1000.0 {
        Ok(v)
    } else {
        Err(format!(
            "{v} is not in (0, 1000] emulated seconds per second"
        ))
    }
}

fn radius(s: &str) -> Result<f32, String> {
    let v = finite(s)?;
    if (0.05..=1.0).contains(&v) {
        Ok(v as f32)
    } else {
        Err(format!("{v} m is not in [0.05, 1] m"))
    }
}

fn chatter(s: &str) -> Result<String, String> {
    if s.len() > MAX_TEXT {
        return Err(format!("{} bytes is more than {MAX_TEXT}", s.len()));
    }
    if !s.is_ascii() {
        return Err("firmware chatter is ASCII text".into());
    }
    Ok(s.to_string())
}

fn cliff_sensors(s: &str) -> Result<[bool; 4], String> {
    let mut on = [false; 4];
    for name in s.split(',').map(str::trim) {
        let k = match name {
            "left" => 0,
            "front-left" => 1,
            "front-right" => 2,
            "right" => 3,
            other => {
                return Err(format!(
                    "`{other}` is not a cliff sensor (left, front-left, front-right, right)"
                ))
            }
        };
        on[k] = true;
    }
    Ok(on)
}

/// The timed faults, fired once each as emulated time passes them.
struct Schedule {
    silence: Option<(f64, Option<f64>)>,
    silenced: bool,
    unsilenced: bool,
    hang_up: Option<f64>,
    force_passive: Option<f64>,
    cliff: Option<(f64, [bool; 4])>,
    wheel_drop: Option<(f64, WheelSide)>,
    /// When the Clean button goes down, then up.
    clean: Option<f64>,
    clean_release: Option<f64>,
}

impl Schedule {
    /// Sets the standing switches and returns the schedule of the timed ones.
    fn start(f: &FaultArgs, faults: &vmsr_sim::emulator::Faults) -> Schedule {
        if let Some(p) = f.drop {
            faults.set_drop_probability(p);
        }
        if let Some(p) = f.duplicate {
            faults.set_duplicate_probability(p);
        }
        if let Some(p) = f.corrupt {
            faults.set_corrupt_probability(p);
        }
        faults.set_text_between_frames(f.text.as_deref());
        faults.set_mode_off_by_one(f.mode_off_by_one);
        Schedule {
            silence: f.silence_at.map(|t| (t, f.silence_for)),
            silenced: false,
            unsilenced: false,
            hang_up: f.hang_up_at,
            force_passive: f.force_passive_at,
            cliff: f
                .cliff_at
                .map(|t| (t, f.cliff_sensors.unwrap_or([false, true, true, false]))),
            wheel_drop: f.wheel_drop_at.map(|t| (t, f.wheel_drop_side)),
            clean: f.press_clean_at,
            clean_release: None,
        }
    }

    /// Fires what is due at emulated time `t`.
    fn fire(&mut self, t: f64, faults: &vmsr_sim::emulator::Faults) {
        if let Some((at, length)) = self.silence {
            if !self.silenced && t >= at {
                self.silenced = true;
                faults.set_silence(true);
                eprintln!("fault: silence at {t:.1} s");
            }
            if let Some(length) = length {
                if self.silenced && !self.unsilenced && t >= at + length {
                    self.unsilenced = true;
                    faults.set_silence(false);
                    eprintln!("fault: silence ends at {t:.1} s");
                }
            }
        }
        if self.hang_up.is_some_and(|at| t >= at) {
            self.hang_up = None;
            faults.hang_up();
            eprintln!("fault: hang-up at {t:.1} s");
        }
        if self.force_passive.is_some_and(|at| t >= at) {
            self.force_passive = None;
            faults.force_passive();
            eprintln!("fault: forced Passive at {t:.1} s");
        }
        if let Some((at, sensors)) = self.cliff {
            if t >= at {
                self.cliff = None;
                faults.set_cliffs(sensors);
                eprintln!("fault: cliff at {t:.1} s");
            }
        }
        if let Some((at, side)) = self.wheel_drop {
            if t >= at {
                self.wheel_drop = None;
                let (l, r) = match side {
                    WheelSide::Left => (true, false),
                    WheelSide::Right => (false, true),
                    WheelSide::Both => (true, true),
                };
                faults.set_wheel_drops(l, r);
                eprintln!("fault: wheel drop at {t:.1} s");
            }
        }
        if self.clean.is_some_and(|at| t >= at) {
            self.clean = None;
            self.clean_release = Some(t + CLEAN_HELD_S);
            faults.set_buttons(vmsr_sim::emulator::faults::CLEAN);
            eprintln!("fault: Clean button pressed at {t:.1} s");
        }
        if self.clean_release.is_some_and(|at| t >= at) {
            self.clean_release = None;
            faults.set_buttons(0);
            eprintln!("fault: Clean button released at {t:.1} s");
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let building = Arc::new(load_building(&args)?);
    let start = match &args.start {
        Some(pose) => *pose,
        None => random_free_pose(
            &building,
            args.radius,
            &mut ChaCha8Rng::seed_from_u64(args.seed),
        )?,
    };
    let options = EmulatorOptions {
        start,
        radius_m: args.radius,
        time_scale: args.time_scale,
        link: args.link.clone(),
        seed: args.seed,
        encoders: (0, 0),
        battery_percent: args.battery_percent,
    };
    let emulator = EmulatorHandle::spawn(Arc::clone(&building), options)
        .context("cannot start the Create 2 emulator")?;
    let mut schedule = Schedule::start(&args.faults, emulator.faults());
    schedule.fire(0.0, emulator.faults());
    // SIGINT and SIGTERM are caught (by main) before the lines a script waits for: a SIGTERM
    // right after them must still stop cleanly (and remove the link).
    outln!("pty {}", emulator.stats().pty.display())?;
    if let Some(link) = &args.link {
        outln!("link {}", link.display())?;
    }
    eprintln!(
        "emulating a Create 2 in building `{}` at x {:.2} m, y {:.2} m, heading {:.0}°, \
         time scale {}, battery {} %",
        building.name,
        start.x,
        start.y,
        start.heading.to_degrees(),
        args.time_scale,
        args.battery_percent
    );
    let every = Duration::try_from_secs_f64(args.status_every).unwrap_or(Duration::ZERO);
    let mut last = Instant::now();
    while super::exit::stop_signal().is_none() {
        std::thread::sleep(Duration::from_millis(20));
        schedule.fire(emulator.stats().emulated_s, emulator.faults());
        if every.is_zero() || last.elapsed() < every {
            continue;
        }
        last = Instant::now();
        let s = emulator.stats();
        let p = read_pose(&emulator.pose_handle());
        eprintln!(
            "t {:.1} s  mode {}  wheels {:.0}/{:.0} mm/s  pose ({:.2}, {:.2}, {:.0}°)  \
             in {} B  out {} B  commands {}  frames {}  hang-ups {}  pty {}",
            s.emulated_s,
            s.mode
                .map_or_else(|| "unknown".to_string(), |m| m.to_string()),
            s.wheel_speeds_mm_s.0,
            s.wheel_speeds_mm_s.1,
            p.x,
            p.y,
            p.heading.to_degrees(),
            s.bytes_in,
            s.bytes_out,
            s.robot.commands,
            s.frames_sent,
            s.hang_ups,
            s.pty.display()
        );
    }
    emulator.shutdown();
    eprintln!("emulator stopped");
    Ok(())
}

fn load_building(args: &Args) -> anyhow::Result<Building> {
    if let Some(map) = &args.map {
        return vmsr_runtime::map::rosmap::load(map)
            .with_context(|| format!("cannot load map {}", map.display()));
    }
    let name = args.building.as_deref().unwrap_or("test");
    splits::building(name).with_context(|| format!("cannot make building `{name}`"))
}

/// `X,Y,HEADING` in metres, metres and degrees (a usage error otherwise).
fn start_pose(text: &str) -> Result<Pose, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y, h] = parts[..] else {
        return Err("expected X,Y,HEADING (metres, metres, degrees)".into());
    };
    let num = |s: &str, what: &str, parse: fn(&str) -> Result<f32, String>| {
        parse(s).map_err(|e| format!("{what}: {e}"))
    };
    Ok(Pose::new(
        num(x, "X", super::arg::metres)?,
        num(y, "Y", super::arg::metres)?,
        num(h, "HEADING", super::arg::degrees)?.to_radians(),
    ))
}
