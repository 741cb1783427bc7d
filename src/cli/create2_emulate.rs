//! `vmsr create2 emulate`: an emulated Create 2 on a pseudo-terminal, for drivers and clients
//! to be tested without a robot. Runs until SIGINT or SIGTERM, then closes the pty and removes
//! the link (a SIGKILL leaves the link dangling; the next run replaces it).

use anyhow::{bail, Context};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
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
    /// Emulated seconds per real second.
    #[arg(long, default_value_t = 1.0)]
    pub time_scale: f64,
    /// Seeds the random start pose and the byte faults.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Start pose `X,Y,HEADING` (metres, metres, degrees counter-clockwise from east);
    /// default: a random free pose from the seed.
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// The body's disc radius, metres.
    #[arg(long, default_value_t = 0.17)]
    pub radius: f32,
    /// Seconds between status lines on stderr (0: none).
    #[arg(long, default_value_t = 5.0)]
    pub status_every: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let building = Arc::new(load_building(&args)?);
    let start = match &args.start {
        Some(text) => parse_start(text)?,
        None => random_free_pose(
            &building,
            args.radius,
            &mut ChaCha8Rng::seed_from_u64(args.seed),
        ),
    };
    let options = EmulatorOptions {
        start,
        radius_m: args.radius,
        time_scale: args.time_scale,
        link: args.link.clone(),
        seed: args.seed,
        encoders: (0, 0),
    };
    let emulator = EmulatorHandle::spawn(Arc::clone(&building), options)
        .context("cannot start the Create 2 emulator")?;
    println!("pty {}", emulator.stats().pty.display());
    if let Some(link) = &args.link {
        println!("link {}", link.display());
    }
    eprintln!(
        "emulating a Create 2 in building `{}` at x {:.2} m, y {:.2} m, heading {:.0}°, \
         time scale {}",
        building.name,
        start.x,
        start.y,
        start.heading.to_degrees(),
        args.time_scale
    );
    stop_on_signals()?;
    let every = Duration::try_from_secs_f64(args.status_every).unwrap_or(Duration::ZERO);
    let mut last = Instant::now();
    while !STOP.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
        if every.is_zero() || last.elapsed() < every {
            continue;
        }
        last = Instant::now();
        let s = emulator.stats();
        let p = read_pose(&emulator.pose_handle());
        eprintln!(
            "t {:.1} s  mode {:?}  wheels {:.0}/{:.0} mm/s  pose ({:.2}, {:.2}, {:.0}°)  \
             in {} B  out {} B  commands {}  frames {}  hang-ups {}  pty {}",
            s.emulated_s,
            s.mode.unwrap_or(vmsr_runtime::create2::OiMode::Off),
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

/// Set by SIGINT / SIGTERM: the main loop then shuts the emulator down cleanly.
static STOP: AtomicBool = AtomicBool::new(false);

fn stop_on_signals() -> anyhow::Result<()> {
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed))
        .context("cannot install the SIGINT / SIGTERM handler")
}

fn load_building(args: &Args) -> anyhow::Result<Building> {
    if let Some(map) = &args.map {
        return vmsr_runtime::map::rosmap::load(map)
            .with_context(|| format!("cannot load map {}", map.display()));
    }
    let name = args.building.as_deref().unwrap_or("test");
    splits::building(name).with_context(|| format!("cannot make building `{name}`"))
}

/// `X,Y,HEADING` in metres, metres and degrees.
fn parse_start(text: &str) -> anyhow::Result<Pose> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y, h] = parts[..] else {
        bail!("--start {text:?}: expected X,Y,HEADING (metres, metres, degrees)");
    };
    let num = |s: &str, what: &str| -> anyhow::Result<f32> {
        s.parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("--start {text:?}: {what} {s:?} is not a number"))
    };
    Ok(Pose::new(
        num(x, "X")?,
        num(y, "Y")?,
        num(h, "HEADING")?.to_radians(),
    ))
}
