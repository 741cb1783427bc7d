//! `vmsr check-models [DIR]`: load each model, check its contract, print it and its
//! single-thread latency (batch 1, median of timed runs after warm-up).
//!
//! A folder holds the exploration models (inverse, affordance, subroutine), and may hold a
//! goal task's meta-controller (`meta.onnx`) too; a goal-task folder (meta and subroutine
//! only, as `vmsr goto` loads it) is checked as such.

use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use vmsr_runtime::nets::{self, Affordance, Inverse, Meta, Subroutine};

#[derive(clap::Args)]
pub struct Args {
    /// Folder holding inverse.onnx, affordance.onnx, subroutine.onnx (and optionally
    /// meta.onnx), or a goal-task folder holding meta.onnx and subroutine.onnx.
    #[arg(default_value = "models")]
    pub dir: PathBuf,
    /// Timed runs per model.
    #[arg(long, default_value_t = 200)]
    pub runs: u32,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.dir.is_dir(),
        "model folder {} does not exist",
        args.dir.display()
    );
    let [inv_path, aff_path, sub_path] = nets::model_paths(&args.dir);
    let meta_path = args.dir.join(nets::META_FILE);
    let runs = args.runs.max(1);
    let has_meta = meta_path.is_file();
    // A goal-task folder needs no ψ or α; an exploration folder needs all three.
    let exploration = !has_meta || inv_path.exists() || aff_path.exists();
    let mut checked = 0;

    let mut affordance = None;
    if exploration {
        let mut inverse = Inverse::load(&inv_path, 1)?;
        fill(inverse.obs_t_mut()?);
        fill(inverse.obs_next_mut()?);
        print_contract(&inv_path, inverse.model().contract());
        let ms = median_ms(runs, || inverse.run().map(|_| ()))?;
        println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");

        let mut aff = Affordance::load(&aff_path, 1)?;
        fill(aff.obs_mut()?);
        print_contract(&aff_path, aff.model().contract());
        let ms = median_ms(runs, || aff.run().map(|_| ()))?;
        println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");
        affordance = Some(aff);
        checked += 2;
    }

    let mut subroutine = Subroutine::load(&sub_path, 1, vmsr_runtime::executor::MAX_HIDDEN)?;
    fill(subroutine.obs_mut()?);
    subroutine.set_z_and_prev_action(0, vmsr_runtime::Action::Stay)?;
    print_contract(&sub_path, subroutine.model().contract());
    let ms = median_ms(runs, || subroutine.run().map(|_| ()))?;
    println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");
    checked += 1;

    if has_meta {
        let mut meta = Meta::load(&meta_path, 1)?;
        fill(meta.obs_mut()?);
        meta.goal_mut()?.copy_from_slice(&[2.0, 0.5]);
        print_contract(&meta_path, meta.model().contract());
        let ms = median_ms(runs, || meta.run().map(|_| ()))?;
        println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");
        nets::check_meta_agree(meta.model(), subroutine.model())
            .context("meta and subroutine models cannot run together")?;
        checked += 1;
    }

    if let Some(affordance) = &affordance {
        nets::check_agree(affordance.model(), subroutine.model())
            .context("affordance and subroutine models cannot run together")?;
    }
    let count = match checked {
        3 => "all three".to_string(),
        n => format!("all {n}"),
    };
    println!(
        "{count} models satisfy contract {}",
        nets::contract::CONTRACT_VERSION
    );
    Ok(())
}

fn print_contract(path: &std::path::Path, contract: &nets::Contract) {
    println!("== {}", path.display());
    println!("{contract}");
}

/// A fixed, non-trivial input pattern (latency must not depend on zeros).
fn fill(buf: &mut [f32]) {
    for (i, v) in buf.iter_mut().enumerate() {
        *v = ((i * 37 % 101) as f32 / 101.0) * 2.0 - 1.0;
    }
}

fn median_ms(
    runs: u32,
    mut step: impl FnMut() -> Result<(), nets::NetError>,
) -> anyhow::Result<f64> {
    for _ in 0..10 {
        step()?;
    }
    let mut times = Vec::with_capacity(runs as usize);
    for _ in 0..runs {
        let t = Instant::now();
        step()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}
