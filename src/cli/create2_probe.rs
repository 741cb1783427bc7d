//! `vmsr create2 probe --port PORT`: connects in Passive mode (the wheels never move) and
//! prints what the robot reports as JSON lines: OI mode, battery, bumpers, wheel drops,
//! cliffs, encoders, and the parser's counters. It is the diagnosis people need when a driver
//! only says "failed to receive data": no line at all means no valid frame arrived, and the
//! error says how many bytes and bad frames came instead. SIGINT or SIGTERM ends it (the
//! robot left in Passive) with status 130 or 143.

use super::exit::{self, Cut, Ended};
use anyhow::Context;
use std::io::Write;
use std::time::{Duration, Instant};
use vmsr_runtime::create2::{Create2, DriverSettings, SerialConnector, STREAM_BAUD};

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct Args {
    /// Serial port of the robot (or the emulator's pty / link).
    #[arg(long)]
    pub port: String,
    /// The Create 2's baud rate: 115200, its default and the only rate the sensor stream fits.
    #[arg(long, default_value_t = 115_200, value_parser = stream_baud, allow_negative_numbers = true)]
    pub baud: u32,
    /// Lines to print, then exit (0: until Ctrl-C).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub count: u64,
    /// Milliseconds between lines, 15 (one stream frame) to 60000.
    #[arg(long, default_value_t = 200, allow_negative_numbers = true,
          value_parser = clap::value_parser!(u64).range(15..=60_000))]
    pub every_ms: u64,
}

/// The only two rates the Create 2's Open Interface speaks.
pub const BAUD_RATES: [u32; 2] = [115_200, 19_200];

/// A baud rate the robot can speak (`--baud`).
pub fn baud(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(b) if BAUD_RATES.contains(&b) => Ok(b),
        _ => Err(format!(
            "`{s}` is not a Create 2 baud rate (115200, or 19200)"
        )),
    }
}

/// The stream's baud rate (`--baud` of commands that stream sensors).
fn stream_baud(s: &str) -> Result<u32, String> {
    match baud(s)? {
        STREAM_BAUD => Ok(STREAM_BAUD),
        b => Err(format!(
            "{b}: the sensor stream (37 bytes every 15 ms) needs 115200; a robot left at {b} \
             returns to 115200 when its battery is taken out"
        )),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let settings = DriverSettings {
        reconnect_attempts: 3,
        ..DriverSettings::default()
    };
    let mut robot = Create2::connect_passive(SerialConnector::new(&args.port, args.baud), settings)
        .with_context(|| format!("probing {}", args.port))?;
    // Also ends a reconnect under way.
    exit::raise_on_stop(robot.interrupt_flag())?;
    let started = Instant::now();
    let mut stdout = std::io::stdout().lock();
    let mut printed = 0;
    while args.count == 0 || printed < args.count {
        let until = Instant::now() + Duration::from_millis(args.every_ms);
        while Instant::now() < until {
            robot.poll(Duration::from_millis(15))?;
            if let Some(signal) = exit::stop_signal() {
                robot.close()?;
                let left = "the robot left in Passive";
                return Err(Ended::with(Cut::Signal(signal), &"", left).into());
            }
        }
        anyhow::ensure!(
            robot.frame_age() < Duration::from_secs(1),
            "{}: no valid sensor frame for {:.1} s (parser: {})",
            args.port,
            robot.frame_age().as_secs_f64(),
            robot.stats().parser
        );
        let s = robot.sensors();
        let line = serde_json::json!({
            "t_s": (started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
            "mode": robot.mode(),
            "battery": {
                "voltage_mv": s.voltage_mv(),
                "current_ma": s.current_ma(),
                "charge_mah": s.battery_charge_mah(),
                "capacity_mah": s.battery_capacity_mah(),
                "charging_state": s.get(21),
            },
            "bumps": { "left": s.bump_left(), "right": s.bump_right() },
            "wheel_drops": { "left": s.wheel_drop_left(), "right": s.wheel_drop_right() },
            "cliffs": s.cliffs(),
            "encoders": { "left": s.left_encoder(), "right": s.right_encoder() },
            "frame_age_ms": robot.frame_age().as_millis() as u64,
            "parser": robot.stats().parser,
        });
        writeln!(stdout, "{line}")
            .and_then(|()| stdout.flush())
            .map_err(|e| anyhow::anyhow!("cannot write to standard output: {e}"))?;
        printed += 1;
    }
    robot.close()?;
    Ok(())
}
