//! `vmsr bench tick [--json]`: per-tick latency on one thread of what the robot does every
//! tick — preprocess a camera frame, run α, run π with h fed back — on the shipped models;
//! then the executor's real schedule, α only every T steps (when a subroutine starts) and π
//! every step, as a mean cost per step. `tools/bench_ort.py` times the same work under
//! onnxruntime for comparison.

use crate::cli::arg::{count, count_from};
use std::path::PathBuf;
use std::time::Instant;
use vmsr_runtime::control::Preprocessor;
use vmsr_runtime::nets::{self, Affordance, Subroutine};

/// Most timed (or warm-up) ticks: the timings are kept, 32 bytes a tick.
const MAX_TICKS: u64 = 1_000_000;
/// Largest camera frame side, as `camera.width` and `camera.height` allow.
const MAX_FRAME_SIDE: u64 = 4096;

#[derive(clap::Args)]
pub struct Args {
    /// Folder holding affordance.onnx and subroutine.onnx.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Timed ticks (1..=1000000; each keeps four timings).
    #[arg(long, default_value_t = 2000, value_parser = count::<usize>(MAX_TICKS))]
    pub ticks: usize,
    /// Untimed ticks first (0..=1000000).
    #[arg(long, default_value_t = 100, value_parser = count_from::<usize>(0, MAX_TICKS))]
    pub warmup: usize,
    /// Camera frame width (resized to the model's if different; 8..=4096, as a config's).
    #[arg(long, default_value_t = 80, value_parser = count_from::<u32>(8, MAX_FRAME_SIDE))]
    pub width: u32,
    /// Camera frame height (8..=4096).
    #[arg(long, default_value_t = 60, value_parser = count_from::<u32>(8, MAX_FRAME_SIDE))]
    pub height: u32,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    // clap bounds each count; checked again for callers that build `Args` themselves.
    anyhow::ensure!(
        (1..=MAX_TICKS as usize).contains(&args.ticks) && args.warmup <= MAX_TICKS as usize,
        "--ticks must be 1..={MAX_TICKS} and --warmup 0..={MAX_TICKS}"
    );
    anyhow::ensure!(
        (8..=MAX_FRAME_SIDE as u32).contains(&args.width)
            && (8..=MAX_FRAME_SIDE as u32).contains(&args.height),
        "--width and --height must be 8..={MAX_FRAME_SIDE}"
    );
    let [_, aff_path, sub_path] = nets::model_paths(&args.models);
    let mut affordance = Affordance::load(&aff_path, 1)?;
    let mut subroutine = Subroutine::load(&sub_path, 1, vmsr_runtime::executor::MAX_HIDDEN)?;
    nets::check_agree(affordance.model(), subroutine.model())?;
    let preprocessor = Preprocessor::new(subroutine.model().contract().input);
    let frame = image::RgbImage::from_fn(args.width, args.height, |x, y| {
        image::Rgb([
            (x * 3 % 256) as u8,
            (y * 5 % 256) as u8,
            ((x + y) % 256) as u8,
        ])
    });
    let hidden = subroutine.hidden_size();
    let mut h = vec![0f32; hidden];
    let total = args.warmup + args.ticks;
    let mut times = [
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
    ];
    for tick in 0..total {
        let t0 = Instant::now();
        preprocessor.write(&frame, subroutine.obs_mut()?)?;
        let t1 = Instant::now();
        affordance.obs_mut()?.copy_from_slice(subroutine.obs_mut()?);
        let logits = affordance.run()?;
        let z = vmsr_runtime::executor::argmax(logits);
        let t2 = Instant::now();
        subroutine.set_z_and_prev_action(z, vmsr_runtime::Action::Forward)?;
        subroutine.h_mut()?.copy_from_slice(&h);
        let (_, h_next) = subroutine.run()?;
        h.copy_from_slice(h_next);
        let t3 = Instant::now();
        if tick >= args.warmup {
            let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
            times[0].push(ms(t0, t3));
            times[1].push(ms(t0, t1));
            times[2].push(ms(t1, t2));
            times[3].push(ms(t2, t3));
        }
    }
    // The executor's schedule: α when a subroutine starts (every T steps), π every step.
    let period = subroutine
        .model()
        .contract()
        .subroutine_length
        .unwrap_or(1)
        .max(1);
    let mut steps = Vec::with_capacity(total);
    let mut z = 0;
    h.fill(0.0);
    for step in 0..total {
        let t0 = Instant::now();
        preprocessor.write(&frame, subroutine.obs_mut()?)?;
        if step % period == 0 {
            affordance.obs_mut()?.copy_from_slice(subroutine.obs_mut()?);
            z = vmsr_runtime::executor::argmax(affordance.run()?);
            h.fill(0.0);
        }
        subroutine.set_z_and_prev_action(z, vmsr_runtime::Action::Forward)?;
        subroutine.h_mut()?.copy_from_slice(&h);
        let (_, h_next) = subroutine.run()?;
        h.copy_from_slice(h_next);
        if step >= args.warmup {
            steps.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let step_mean = steps.iter().sum::<f64>() / steps.len().max(1) as f64;
    for t in times.iter_mut() {
        t.sort_by(f64::total_cmp);
    }
    let pct = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let [tick, pre, aff, sub] = &times;
    let c = subroutine.model().contract();
    if args.json {
        let out = serde_json::json!({
            "runtime": "tract",
            "threads": 1,
            "models": args.models,
            "image": {"width": c.input.width, "height": c.input.height},
            "frame": {"width": args.width, "height": args.height},
            "hidden_size": hidden,
            "ticks": args.ticks,
            "tick_p50_ms": pct(tick, 0.5),
            "tick_p99_ms": pct(tick, 0.99),
            "tick_mean_ms": tick.iter().sum::<f64>() / tick.len() as f64,
            "preprocess_p50_ms": pct(pre, 0.5),
            "affordance_p50_ms": pct(aff, 0.5),
            "subroutine_p50_ms": pct(sub, 0.5),
            "subroutine_length": period,
            "step_mean_ms": step_mean,
        });
        outln!("{out}")?;
    } else {
        outln!(
            "tract, 1 thread, {} ticks, models {} ({}x{}, Hd {hidden}), frame {}x{}",
            args.ticks,
            args.models.display(),
            c.input.width,
            c.input.height,
            args.width,
            args.height
        )?;
        outln!(
            "tick p50 {:.3} ms  p99 {:.3} ms",
            pct(tick, 0.5),
            pct(tick, 0.99)
        )?;
        outln!(
            "  preprocess p50 {:.3} ms, affordance p50 {:.3} ms, subroutine p50 {:.3} ms",
            pct(pre, 0.5),
            pct(aff, 0.5),
            pct(sub, 0.5)
        )?;
        outln!(
            "executor's schedule (α every {period} steps, π every step): {step_mean:.3} ms a step on average"
        )?;
    }
    Ok(())
}
