//! `vmsr dataset interact|walks|index`: make the training datasets (see `vmsr_sim::dataset`
//! for the format, sharding and crash safety).
//!
//! Every count has a range, checked by clap before anything is made (the library checks the
//! same ranges, and that an episode's frames fit in memory).

use super::arg::{self, count, count_from};
use anyhow::Context;
use std::path::PathBuf;
use vmsr_sim::dataset::{
    self, DatasetKind, DatasetSpec, RunOptions, ShardSelection, MAX_EPISODES, MAX_JOBS, MAX_STEPS,
};

/// Walk clips in the paper's video dataset (217K clips), for the time estimate.
const PAPER_WALK_CLIPS: f64 = 217_000.0;

#[derive(clap::Subcommand)]
pub enum Command {
    /// Random interaction for the inverse model: L uniform left/right/forward actions per start.
    Interact(InteractArgs),
    /// Expert walks (the egocentric videos): L expert moves per clip, frames only.
    Walks(WalksArgs),
    /// Rebuild DIR/manifest.json from the shard sidecars (after a multi-machine run).
    Index {
        /// The dataset folder.
        dir: PathBuf,
    },
}

#[derive(clap::Args)]
pub struct InteractArgs {
    /// Split whose buildings are used.
    #[arg(long, default_value = "train-inverse")]
    pub split: String,
    /// Random start locations (episodes), 1..=10000000.
    #[arg(long, default_value_t = 1500, value_parser = count::<usize>(MAX_EPISODES as u64))]
    pub starts: usize,
    /// Actions per start (an episode has steps + 1 frames), 1..=100000.
    #[arg(long, default_value_t = 30, value_parser = count::<usize>(MAX_STEPS as u64))]
    pub steps: usize,
    #[command(flatten)]
    pub common: CommonArgs,
}

#[derive(clap::Args)]
pub struct WalksArgs {
    /// Split whose buildings are used.
    #[arg(long, default_value = "train-video")]
    pub split: String,
    /// Number of walk clips (episodes), 1..=10000000.
    #[arg(long, value_parser = count::<usize>(MAX_EPISODES as u64))]
    pub clips: usize,
    /// Moves per clip (a clip has len + 1 frames), 1..=100000.
    #[arg(long, default_value_t = 40, value_parser = count::<usize>(MAX_STEPS as u64))]
    pub len: usize,
    /// Chance per move, 0..=1, that the walker walks straight up to what is ahead until it is
    /// closer than a robot's step, then turns away (0: it always keeps its clearance).
    #[arg(long, default_value_t = 0.0, value_parser = arg::chance)]
    pub approach_rate: f32,
    /// Chance per clip, 0..=1, that the walker starts facing an obstacle a step ahead, so
    /// that the clip opens with the turns that recover (0: starts anywhere, facing its path).
    #[arg(long, default_value_t = 0.0, value_parser = arg::chance)]
    pub recovery_rate: f32,
    #[command(flatten)]
    pub common: CommonArgs,
}

#[derive(clap::Args)]
pub struct CommonArgs {
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Dataset seed; with the other settings it decides every byte.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Make only shards k with k % n == i (several processes or machines share one dataset).
    #[arg(long, default_value = "0/1")]
    pub shard: ShardSelection,
    /// Worker threads on this machine, 0..=256; 0 = all cores.
    #[arg(long, default_value_t = 0, value_parser = count_from::<usize>(0, MAX_JOBS as u64))]
    pub jobs: usize,
    /// Frame width in pixels (the models' input size), 8..=4096.
    #[arg(long, default_value_t = 80, value_parser = count_from::<u32>(8, 4096))]
    pub width: u32,
    /// Frame height in pixels, 8..=4096.
    #[arg(long, default_value_t = 60, value_parser = count_from::<u32>(8, 4096))]
    pub height: u32,
    /// Horizontal field of view, degrees, 10..=170.
    #[arg(long, default_value_t = 60.0, value_parser = arg::hfov)]
    pub hfov: f32,
    /// Episodes per shard, 1..=1000000.
    #[arg(long, default_value_t = 100, value_parser = count::<usize>(1_000_000))]
    pub per_shard: usize,
    /// Domain randomisation: each episode in a look of its own (colours, floor and wall
    /// textures, light, white balance, sensor noise, blur; `vmsr sim view --style sample:N`
    /// shows them) and a field of view within 4° of --hfov.
    #[arg(long)]
    pub randomise: bool,
    /// Replace a complete dataset, or shards of a different one, in the output folder.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Interact(a) => make(
            DatasetKind::Interact,
            a.split,
            (a.starts, a.steps),
            (0.0, 0.0),
            a.common,
        ),
        Command::Walks(a) => make(
            DatasetKind::Walks,
            a.split,
            (a.clips, a.len),
            (a.approach_rate, a.recovery_rate),
            a.common,
        ),
        Command::Index { dir } => {
            // Every error names the folder or file at fault.
            let manifest = dataset::index(&dir)?;
            outln!(
                "{}: {} {} episodes in {} shards; wrote {}",
                dir.display(),
                manifest.episodes,
                manifest.kind.name(),
                manifest.shards.len(),
                dir.join("manifest.json").display()
            )?;
            Ok(())
        }
    }
}

fn make(
    kind: DatasetKind,
    split: String,
    (episodes, steps): (usize, usize),
    (approach_rate, recovery_rate): (f32, f32),
    c: CommonArgs,
) -> anyhow::Result<()> {
    let spec = DatasetSpec {
        kind,
        split,
        seed: c.seed,
        episodes,
        steps,
        width: c.width,
        height: c.height,
        hfov_deg: c.hfov,
        per_shard: c.per_shard,
        approach_rate,
        recovery_rate,
        randomise: c.randomise,
    };
    let options = RunOptions {
        shards: c.shard,
        jobs: c.jobs,
        force: c.force,
        progress: !c.quiet,
    };
    // The errors name the folder or file at fault; the context says what was being done.
    let report = dataset::generate(&c.out, &spec, &options)
        .with_context(|| format!("cannot make the {} dataset", kind.name()))?;
    let secs = report.seconds.max(1e-9);
    outln!(
        "{}: {} shards written, {} already done; {} episodes, {} frames in {:.1} s \
         ({:.1} episodes/s, {:.0} frames/s)",
        c.out.display(),
        report.shards_written,
        report.shards_skipped,
        report.episodes_written,
        report.frames_written,
        report.seconds,
        report.episodes_written as f64 / secs,
        report.frames_written as f64 / secs,
    )?;
    if kind == DatasetKind::Walks && report.episodes_written > 0 {
        let hours = PAPER_WALK_CLIPS / (report.episodes_written as f64 / secs) / 3600.0;
        outln!(
            "at this rate the paper's {PAPER_WALK_CLIPS} clips of {} frames at {}x{} would take \
             {hours:.2} h here with the same --jobs",
            steps + 1,
            c.width,
            c.height
        )?;
    }
    if report.manifest_written {
        outln!("complete: {}", c.out.join("manifest.json").display())?;
    } else {
        outln!(
            "other shards are not done yet; the process that finishes last writes manifest.json \
             (or run `vmsr dataset index {}`)",
            c.out.display()
        )?;
    }
    Ok(())
}
