//! `vmsr check-models [DIR]`: load each model, check its contract, print it and its
//! single-thread latency (batch 1, median of timed runs after warm-up).

use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use vmsr::nets::{self, Affordance, Inverse, Subroutine};

#[derive(clap::Args)]
pub struct Args {
    /// Folder holding inverse.onnx, affordance.onnx, subroutine.onnx.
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
    let runs = args.runs.max(1);

    let mut inverse = Inverse::load(&inv_path, 1)?;
    fill(inverse.obs_t_mut()?);
    fill(inverse.obs_next_mut()?);
    print_contract(&inv_path, inverse.model().contract());
    let ms = median_ms(runs, || inverse.run().map(|_| ()))?;
    println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");

    let mut affordance = Affordance::load(&aff_path, 1)?;
    fill(affordance.obs_mut()?);
    print_contract(&aff_path, affordance.model().contract());
    let ms = median_ms(runs, || affordance.run().map(|_| ()))?;
    println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");

    let mut subroutine = Subroutine::load(&sub_path, 1, vmsr::agent::MAX_HIDDEN)?;
    fill(subroutine.obs_mut()?);
    subroutine.set_z_and_prev_action(0, vmsr::Action::Stay)?;
    print_contract(&sub_path, subroutine.model().contract());
    let ms = median_ms(runs, || subroutine.run().map(|_| ()))?;
    println!("latency (1 thread, batch 1): p50 {ms:.3} ms\n");

    nets::check_agree(affordance.model(), subroutine.model())
        .context("affordance and subroutine models cannot run together")?;
    println!(
        "all three models satisfy contract {}",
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
