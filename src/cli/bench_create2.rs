//! `vmsr bench create2`: the Create 2 link's two figures (benchmarks, not tests).
//! - parser throughput: checksummed frames with noise and corruption through the stream
//!   parser, one thread, compared with what a 115200-baud line can deliver;
//! - `--soak-s N`: the real driver against the emulator in real time (15 ms frames) for N
//!   seconds of continuous moves, auditing every frame (sent by the emulator vs parsed by the
//!   driver) and sampling the process's resident memory.

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use std::time::{Duration, Instant};
use vmsr_runtime::create2::{
    encode_frame, Create2, DriverSettings, SensorValues, SerialConnector, StreamParser, STREAM_IDS,
};
use vmsr_runtime::hal::Base;
use vmsr_runtime::Action;
use vmsr_sim::emulator::{EmulatorHandle, EmulatorOptions};
use vmsr_sim::eval::start_pose;
use vmsr_sim::splits;

/// Bytes a second a 115200 8N1 line carries (10 bits a byte).
const LINE_BYTES_PER_S: f64 = 11_520.0;

#[derive(clap::Args)]
pub struct Args {
    /// Seconds of parsing to time.
    #[arg(long, default_value_t = 2.0, value_parser = super::arg::seconds(600.0))]
    pub seconds: f64,
    /// Also soak the driver against the emulator for this many seconds (README: 600).
    #[arg(long, value_parser = super::arg::seconds(86_400.0))]
    pub soak_s: Option<f64>,
    /// Building the emulated robot drives in during the soak.
    #[arg(long, default_value = "test")]
    pub building: String,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut result = serde_json::json!({ "parser": parser_throughput(args.seconds) });
    if let Some(s) = args.soak_s {
        result["soak"] = soak(&args.building, s)?;
    }
    if args.json {
        outln!("{result:#}")?;
    } else {
        let p = &result["parser"];
        outln!(
            "parser: {:.1} MB/s, {:.0} frames/s ({:.0}x a 115200-baud line), {} bad frames skipped",
            p["megabytes_per_second"].as_f64().unwrap_or(0.0),
            p["frames_per_second"].as_f64().unwrap_or(0.0),
            p["times_line_rate"].as_f64().unwrap_or(0.0),
            p["bad_frames"]
        )?;
        if let Some(s) = result.get("soak") {
            outln!(
                "soak: {:.0} s, {} moves, frames sent {}, parsed {}, lost {}, bad {}; RSS {} -> {} KiB (max {})",
                s["seconds"].as_f64().unwrap_or(0.0),
                s["moves"],
                s["frames_sent"],
                s["frames_parsed"],
                s["frames_lost"],
                s["bad_frames"],
                s["rss_kib_first"],
                s["rss_kib_last"],
                s["rss_kib_max"]
            )?;
        }
    }
    Ok(())
}

/// A realistic hostile stream: 1 frame in 50 corrupted, some ASCII text, parsed repeatedly.
fn parser_throughput(seconds: f64) -> serde_json::Value {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut bytes = Vec::new();
    let mut v = SensorValues::default();
    for k in 0..20_000 {
        v.set(43, rng.random::<i16>() as i32);
        v.set(44, rng.random::<i16>() as i32);
        v.set(7, rng.random_range(0..16));
        let mut f = encode_frame(&STREAM_IDS, &v)
            .map(|f| f.to_vec())
            .unwrap_or_default();
        if k % 50 == 0 {
            let at = rng.random_range(0..f.len());
            f[at] ^= 0x5a;
        }
        if k % 500 == 0 {
            bytes.extend_from_slice(b"bl-start\r\n");
        }
        bytes.extend(f);
    }
    let mut parser = StreamParser::expecting(&STREAM_IDS);
    let mut frames = 0u64;
    let mut passes = 0u64;
    let started = Instant::now();
    while started.elapsed().as_secs_f64() < seconds {
        parser.feed(&bytes, |_| frames += 1);
        passes += 1;
    }
    let s = started.elapsed().as_secs_f64();
    let bps = (passes * bytes.len() as u64) as f64 / s;
    serde_json::json!({
        "megabytes_per_second": bps / 1e6,
        "frames_per_second": frames as f64 / s,
        "times_line_rate": bps / LINE_BYTES_PER_S,
        "bytes": passes * bytes.len() as u64,
        "bad_frames": parser.stats().bad_frames(),
        "frame_bytes": bytes.len() / 20_000,
    })
}

fn rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn soak(building: &str, seconds: f64) -> anyhow::Result<serde_json::Value> {
    let building = Arc::new(splits::building(building)?);
    let start = start_pose(&building, 0.17, 0)?;
    let emulator = EmulatorHandle::spawn(Arc::clone(&building), EmulatorOptions::new(start))
        .context("cannot start the emulator")?;
    let port = SerialConnector::new(emulator.path().to_string_lossy(), 115_200);
    let mut robot = Create2::connect(port, DriverSettings::default(), start)?;
    // Count from a quiet link: everything sent from here on must be parsed.
    robot.quiesce()?;
    let (sent0, parsed0) = (emulator.stats().frames_sent, robot.stats().parser.frames);
    robot.resume_stream()?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut rss = Vec::new();
    let mut next_sample = Instant::now() + Duration::from_secs(5);
    let mut moves = 0u64;
    let mut collisions = 0u64;
    let started = Instant::now();
    while started.elapsed().as_secs_f64() < seconds {
        let action = [
            Action::Left,
            Action::Right,
            Action::Forward,
            Action::Forward,
        ][rng.random_range(0..4)];
        collisions += u64::from(robot.execute(action)?.is_collision());
        moves += 1;
        if Instant::now() >= next_sample {
            rss.extend(rss_kib());
            next_sample += Duration::from_secs(5);
        }
    }
    robot.quiesce()?;
    let e = emulator.stats();
    let d = robot.stats();
    let sent = e.frames_sent - sent0;
    let parsed = d.parser.frames - parsed0;
    let result = serde_json::json!({
        "seconds": started.elapsed().as_secs_f64(),
        "moves": moves,
        "collisions": collisions,
        "frames_sent": sent,
        "frames_parsed": parsed,
        "frames_lost": sent as i64 - parsed as i64,
        "bad_frames": d.parser.bad_frames(),
        "pty_bytes_unwritten": e.bytes_unwritten,
        "watchdog_stops": d.watchdog_stops,
        "stalls_recovered": d.stalls_recovered,
        "reconnects": d.reconnects,
        "rss_kib_first": rss.first(),
        "rss_kib_last": rss.last(),
        "rss_kib_max": rss.iter().max(),
        "rss_samples": rss.len(),
    });
    robot.close()?;
    emulator.shutdown();
    Ok(result)
}
