//! `vmsr check-models [DIR]`: load each model, check its contract, print it and its
//! single-thread latency (batch 1, median of timed runs after warm-up).
//!
//! A folder holds the exploration models (inverse, affordance, subroutine), and may hold a
//! goal task's meta-controller (`meta.onnx`) too; a goal-task folder (meta and subroutine
//! only, as `vmsr goto` loads it) is checked as such.
//!
//! What passes here runs on the robot: besides one call per model, the agents the control
//! loop builds are stepped on preprocessed frames for a few subroutine periods, with h fed
//! back, previous actions sampled, z chosen by α (or μ) across a period boundary and then
//! fixed to every subroutine in turn. A model that only fails once its own state comes back
//! (or for z ≠ 0, or after "forward") is refused here, not at the robot's second tick.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vmsr_runtime::config::ActionMode;
use vmsr_runtime::control::Preprocessor;
use vmsr_runtime::executor::{
    Agent, Chooser, ExploreAgent, GoalAgent, GoalSettings, ZRule, MAX_HIDDEN,
};
use vmsr_runtime::input::FileKind;
use vmsr_runtime::nets::{self, Affordance, Inverse, Meta, Subroutine};

/// Most timed runs per model: 100,000 runs of the shipped models take minutes.
const MAX_RUNS: u64 = 100_000;
/// Ticks per rehearsal leg: enough to cross a period boundary for the usual T, bounded for
/// models that declare long subroutines.
const REHEARSAL_TICKS: usize = 64;
/// Ticks per fixed z, h fed back from the first.
const TICKS_PER_Z: usize = 8;

#[derive(clap::Args)]
pub struct Args {
    /// Folder holding inverse.onnx, affordance.onnx, subroutine.onnx (and optionally
    /// meta.onnx), or a goal-task folder holding meta.onnx and subroutine.onnx.
    #[arg(default_value = "models")]
    pub dir: PathBuf,
    /// Timed runs per model.
    #[arg(long, default_value_t = 200, value_parser = crate::cli::arg::count::<u32>(MAX_RUNS))]
    pub runs: u32,
}

/// The model folder is a folder: a missing path, a file or a device each say what they are.
fn check_folder(dir: &Path) -> anyhow::Result<()> {
    let meta = match std::fs::metadata(dir) {
        Ok(meta) => meta,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            anyhow::bail!("model folder {} does not exist", dir.display())
        }
        Err(e) => anyhow::bail!("cannot read model folder {}: {e}", dir.display()),
    };
    let what = FileKind::of(meta.file_type());
    if what == FileKind::Directory {
        return Ok(());
    }
    let hint = match dir
        .parent()
        .filter(|p| what == FileKind::File && !p.as_os_str().is_empty())
    {
        Some(parent) => format!(
            " (check-models takes the folder that holds the models, such as {})",
            parent.display()
        ),
        None => " (check-models takes the folder that holds the models)".to_string(),
    };
    anyhow::bail!(
        "model folder {}: is {what}, not a folder{hint}",
        dir.display()
    )
}

pub fn run(args: Args) -> anyhow::Result<()> {
    check_folder(&args.dir)?;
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
        print_contract(&inv_path, inverse.model().contract())?;
        let ms = median_ms(runs, || inverse.run().map(|_| ()))?;
        outln!("latency (1 thread, batch 1): p50 {ms:.3} ms\n")?;

        let mut aff = Affordance::load(&aff_path, 1)?;
        fill(aff.obs_mut()?);
        print_contract(&aff_path, aff.model().contract())?;
        let ms = median_ms(runs, || aff.run().map(|_| ()))?;
        outln!("latency (1 thread, batch 1): p50 {ms:.3} ms\n")?;
        affordance = Some(aff);
        checked += 2;
    }

    let mut subroutine = Subroutine::load(&sub_path, 1, MAX_HIDDEN)?;
    fill(subroutine.obs_mut()?);
    subroutine.set_z_and_prev_action(0, vmsr_runtime::Action::Stay)?;
    print_contract(&sub_path, subroutine.model().contract())?;
    let ms = median_ms(runs, || subroutine.run().map(|_| ()))?;
    outln!("latency (1 thread, batch 1): p50 {ms:.3} ms\n")?;
    checked += 1;

    if has_meta {
        let mut meta = Meta::load(&meta_path, 1)?;
        fill(meta.obs_mut()?);
        meta.goal_mut()?.copy_from_slice(&[2.0, 0.5]);
        print_contract(&meta_path, meta.model().contract())?;
        let ms = median_ms(runs, || meta.run().map(|_| ()))?;
        outln!("latency (1 thread, batch 1): p50 {ms:.3} ms\n")?;
        nets::check_meta_agree(meta.model(), subroutine.model())
            .context("meta and subroutine models cannot run together")?;
        // The goal agent gets its own π: the exploration agent below takes this one.
        let pi = Subroutine::load(&sub_path, 1, MAX_HIDDEN)?;
        let settings = GoalSettings {
            action: ActionMode::Sample,
            seed: 0,
        };
        let mut agent = GoalAgent::new(meta, pi, settings)
            .context("meta and subroutine models cannot run together")?;
        let goals = [[2.0, 0.5], [0.4, -1.2], [6.0, 3.0]];
        let ticks = rehearse(&mut agent, REHEARSAL_TICKS, |agent, tick| {
            agent.set_goal(goals[tick % goals.len()])
        })
        .with_context(|| rehearsal_failed(&meta_path, &sub_path))?;
        outln!("goal agent (μ, π): {ticks} ticks in the control loop's order, h fed back\n")?;
        checked += 1;
    }

    if let Some(affordance) = affordance {
        nets::check_agree(affordance.model(), subroutine.model())
            .context("affordance and subroutine models cannot run together")?;
        let settings = vmsr_runtime::executor::AgentSettings {
            z: vmsr_runtime::config::ZMode::Affordance,
            action: ActionMode::Sample,
            prev_action: vmsr_runtime::config::PrevAction::Chosen,
            seed: 0,
        };
        let mut agent = ExploreAgent::new(affordance, subroutine, settings)
            .context("affordance and subroutine models cannot run together")?;
        let mut ticks = rehearse(&mut agent, REHEARSAL_TICKS, |_, _| {})
            .with_context(|| rehearsal_failed(&aff_path, &sub_path))?;
        for z in 0..agent.num_subroutines() {
            agent
                .executor_mut()
                .chooser_mut()
                .set_rule(ZRule::Fixed(vec![z]))?;
            agent.reset();
            ticks += rehearse(&mut agent, TICKS_PER_Z, |_, _| {}).with_context(|| {
                format!(
                    "with z fixed to {z}: {}",
                    rehearsal_failed(&aff_path, &sub_path)
                )
            })?;
        }
        outln!(
            "exploration agent (α, π): {ticks} ticks in the control loop's order, h fed back, \
             every z\n"
        )?;
    }
    let count = match checked {
        3 => "all three".to_string(),
        n => format!("all {n}"),
    };
    outln!(
        "{count} models satisfy contract {}",
        nets::contract::CONTRACT_VERSION
    )?;
    Ok(())
}

fn rehearsal_failed(chooser: &Path, subroutine: &Path) -> String {
    format!(
        "{} and {} load, but fail when run as the control loop runs them (h fed back, z switched)",
        chooser.display(),
        subroutine.display()
    )
}

/// Steps `agent` as the control loop does for `ticks` ticks, or at least one period and two
/// more (so z is chosen twice), whichever is longer up to twice `ticks`: a synthetic camera
/// frame, moving each tick, preprocessed into the frame buffer, `before` run, then one step.
/// Returns the ticks run.
fn rehearse<C: Chooser>(
    agent: &mut Agent<C>,
    ticks: usize,
    mut before: impl FnMut(&mut Agent<C>, usize),
) -> anyhow::Result<usize> {
    let spec = agent.input_spec();
    let preprocessor = Preprocessor::new(spec);
    let (w, h) = (spec.width as u32, spec.height as u32);
    let ticks = (agent.subroutine_length() + 2).clamp(ticks, 2 * ticks);
    for tick in 0..ticks {
        let t = tick as u32;
        let frame = image::RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([
                ((x + 7 * t) * 3 % 256) as u8,
                ((y + 5 * t) * 5 % 256) as u8,
                ((x + y + t) % 256) as u8,
            ])
        });
        preprocessor
            .write(&frame, agent.frame_mut()?)
            .context("preprocessing a frame")?;
        before(agent, tick);
        agent
            .step()
            .with_context(|| format!("at tick {}", tick + 1))?;
    }
    Ok(ticks)
}

fn print_contract(path: &std::path::Path, contract: &nets::Contract) -> anyhow::Result<()> {
    outln!("== {}", path.display())?;
    outln!("{contract}")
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
