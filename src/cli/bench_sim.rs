//! `vmsr bench sim`: first-person rendering throughput on one thread (a benchmark, not a test).

use anyhow::Context;
use std::sync::Arc;
use std::time::Duration;
use vmsr_sim::bench::{bench_poses, bench_render};
use vmsr_sim::render::{CameraModel, Renderer};
use vmsr_sim::splits;

/// habitat-sim's reported RGB rate at 128x128 on a GPU, for comparison.
const HABITAT_SIM_GPU_FPS_128: f64 = 4093.0;

#[derive(clap::Args)]
pub struct Args {
    /// Frame width in pixels.
    #[arg(long, default_value_t = 128, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub width: u32,
    /// Frame height in pixels.
    #[arg(long, default_value_t = 128, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub height: u32,
    /// Building to render (see `vmsr sim list`).
    #[arg(long, default_value = "test")]
    pub building: String,
    /// Seconds to keep rendering.
    #[arg(long, default_value_t = 2.0, value_parser = super::arg::seconds(600.0))]
    pub seconds: f64,
    /// Distinct random poses rendered round robin.
    #[arg(long, default_value_t = 512, value_parser = super::arg::count::<usize>(100_000))]
    pub poses: usize,
    /// Only poses that see furniture in at least a quarter of the frame's columns (the
    /// costlier case: those columns cast a second ray for the wall behind the piece).
    #[arg(long)]
    pub furniture_in_view: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.poses == 0 {
        anyhow::bail!("--poses 0: expected at least one pose");
    }
    let building = Arc::new(splits::building(&args.building)?);
    let camera = CameraModel {
        height_m: 1.2,
        pitch_deg: -15.0,
        hfov_deg: 60.0,
        width: args.width,
        height: args.height,
    };
    let renderer =
        Renderer::new(Arc::clone(&building), camera).context("cannot set up the renderer")?;
    let poses = if args.furniture_in_view {
        // Draw candidates until enough see furniture; a floor without any is an error.
        let candidates = bench_poses(&building, args.poses * 50, 0)?;
        let wanted = args.width as usize / 4;
        let poses: Vec<_> = candidates
            .into_iter()
            .filter(|p| renderer.furniture_columns(p) >= wanted)
            .take(args.poses)
            .collect();
        if poses.len() < args.poses {
            anyhow::bail!(
                "--furniture-in-view: only {} of {} poses in `{}` see furniture",
                poses.len(),
                args.poses,
                building.name
            );
        }
        poses
    } else {
        bench_poses(&building, args.poses, 0)?
    };
    let result = bench_render(
        &building.name,
        &renderer,
        &poses,
        Duration::from_secs_f64(args.seconds),
    );
    if args.json {
        let mut value = serde_json::to_value(&result)?;
        if let Some(map) = value.as_object_mut() {
            map.insert("threads".into(), 1.into());
            map.insert("furniture_in_view".into(), args.furniture_in_view.into());
            map.insert("profile".into(), profile().into());
        }
        outln!("{value}")?;
    } else {
        outln!(
            "{}{} at {}x{}, one thread ({} build): {:.0} frames/s, {:.2} ns/pixel, {} frames in {:.2} s",
            result.building,
            if args.furniture_in_view {
                " (furniture in view)"
            } else {
                ""
            },
            result.width,
            result.height,
            profile(),
            result.frames_per_second,
            result.nanoseconds_per_pixel,
            result.frames,
            result.seconds
        )?;
        if let (Some(fps), Some(cpu)) = (result.frames_per_cpu_second, result.cpu_seconds) {
            outln!("{fps:.0} frames per CPU second ({cpu:.2} s on the CPU)")?;
        }
        if args.width == 128 && args.height == 128 {
            outln!(
                "(habitat-sim reports {HABITAT_SIM_GPU_FPS_128} RGB frames/s at 128x128 on a GPU)"
            )?;
        }
    }
    Ok(())
}

fn profile() -> &'static str {
    if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    }
}
