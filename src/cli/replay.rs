//! `vmsr replay RUN_DIR --models DIR`: feeds the frames a run saw (`vmsr run
//! --record-frames` keeps them in `RUN_DIR/frames/`) through another set of models, with the
//! run's seed and z and action rules, and reports where the chosen subroutine and action
//! differ from the run's and by how much the probabilities moved: step by step (`--json
//! FILE`), in total (standard output) and as a picture (`RUN_DIR/replay.png` or `--picture
//! FILE`). Same models, same frames, same seed: the same decisions, to the bit. This is the
//! check a deployer runs before putting new models on the robot.
//!
//! The replayed agent runs free over the recorded frames: its own previous action and its
//! own z draws feed its next step, as on the robot. So after the first difference the two
//! runs may part ways for good; the first differing step is reported apart.

use super::output;
use super::report::{text, BACKGROUND, INK, LABEL_H};
use anyhow::{bail, Context};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};
use vmsr_runtime::config::{ActionMode, Config, PrevAction, ZMode};
use vmsr_runtime::control::{FrameSink, Preprocessor, StepEntry};
use vmsr_runtime::draw::{fill, palette};
use vmsr_runtime::executor::{AgentSettings, ExploreAgent, MAX_HIDDEN};
use vmsr_runtime::input;
use vmsr_runtime::nets::{self, Affordance, Subroutine};

/// The frames' folder in a run folder.
pub const FRAMES: &str = "frames";

/// The replay picture's name in a run folder.
pub const REPLAY_PNG: &str = "replay.png";

#[derive(clap::Args)]
pub struct Args {
    /// A run folder written by `vmsr run --record-frames`.
    pub run_dir: PathBuf,
    /// The models to replay it with (a folder with affordance.onnx and subroutine.onnx).
    #[arg(long)]
    pub models: PathBuf,
    /// Write every step's comparison (and the totals) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the picture here instead of RUN_DIR/replay.png.
    #[arg(long)]
    pub picture: Option<PathBuf>,
}

/// The file name of step `step`'s frame.
pub fn frame_name(step: u32) -> String {
    format!("{step:06}.png")
}

/// Whether `name` is one a run's frame sink writes.
fn is_frame_name(name: &str) -> bool {
    name.len() == 10 && name.ends_with(".png") && name[..6].bytes().all(|b| b.is_ascii_digit())
}

/// Removes an earlier run's frames from `out/frames/` (and the folder): only files named as a
/// run names them; anything else there is refused, not removed. A folder the config's
/// camera replays from is an input and is refused too.
pub(crate) fn clear_frames(out: &Path, config: &Config) -> anyhow::Result<()> {
    let dir = out.join(FRAMES);
    let Ok(meta) = std::fs::symlink_metadata(&dir) else {
        return Ok(());
    };
    if !meta.is_dir() {
        bail!(
            "{}: is {}, not the frames folder a run writes; move it away",
            dir.display(),
            input::FileKind::of(meta.file_type())
        );
    }
    if let vmsr_runtime::camera::CameraSource::Folder { path, .. } = &config.camera.source {
        if output::same_place(path, &dir)? {
            bail!(
                "{}: is the camera's folder in the config; a run here would remove the frames \
                 it replays (choose another --out)",
                dir.display()
            );
        }
    }
    let entries =
        std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let mut frames = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot read {}", dir.display()))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let kind = entry
            .file_type()
            .map_err(|e| anyhow::anyhow!("{}: {e}", entry.path().display()))?;
        if !kind.is_file() || !is_frame_name(&name) {
            bail!(
                "{}: holds {name}, which a run did not write; move it away (the folder's frames \
                 would otherwise be removed with it)",
                dir.display()
            );
        }
        frames.push(entry.path());
    }
    for frame in frames {
        std::fs::remove_file(&frame)
            .with_context(|| format!("cannot remove the earlier run's {}", frame.display()))?;
    }
    std::fs::remove_dir(&dir).with_context(|| format!("cannot remove {}", dir.display()))
}

/// The control loop's frame sink for `out/frames/`: each frame as a PNG, written whole
/// (temporary and rename), so a killed run leaves every frame it kept and no half one.
pub(crate) fn frame_sink(out: &Path) -> FrameSink {
    let dir = out.join(FRAMES);
    Box::new(move |step, frame| {
        output::save_png(&dir.join(frame_name(step)), frame).map_err(std::io::Error::other)
    })
}

/// One step of a replay beside the run's.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Compared {
    pub step: u32,
    pub z: (usize, usize),
    pub action: (String, String),
    /// Largest change of π's action probabilities.
    pub action_probs_moved: f32,
    /// Largest change of α's softmax, on steps where both drew z.
    pub affordance_probs_moved: Option<f32>,
}

impl Compared {
    fn same(&self) -> bool {
        self.z.0 == self.z.1 && self.action.0 == self.action.1
    }
}

fn largest_change(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != b.len() {
        return f32::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dir = &args.run_dir;
    let log_path = dir.join("run.jsonl");
    let summary_path = dir.join("summary.json");
    let picture = args.picture.clone().unwrap_or_else(|| dir.join(REPLAY_PNG));
    let inputs = output::Inputs::new()
        .file(&log_path)
        .file(&summary_path)
        .folder(&dir.join(FRAMES))
        .folder(&args.models);
    let mut outputs = output::Outputs::new(inputs);
    outputs.file("--picture", &picture)?;
    if let Some(json) = &args.json {
        outputs.file("--json", json)?;
    }
    let log = super::report::read_log(dir)?;
    if log.entries.is_empty() {
        bail!("{}: has no complete step to replay", log_path.display());
    }
    let summary = read_summary(&summary_path)?;
    let settings = agent_settings(&summary, &summary_path)?;
    let frames_dir = dir.join(FRAMES);
    if !frames_dir.is_dir() {
        bail!(
            "{}: no {FRAMES}/ in it: the run kept no frames (record them with `vmsr run \
             --record-frames`)",
            dir.display()
        );
    }
    anyhow::ensure!(
        args.models.is_dir(),
        "--models {}: no such model folder",
        args.models.display()
    );
    let [_, aff_path, sub_path] = nets::model_paths(&args.models);
    let mut agent = ExploreAgent::new(
        Affordance::load(&aff_path, 1)?,
        Subroutine::load(&sub_path, 1, MAX_HIDDEN)?,
        settings.clone(),
    )?;
    let pre = Preprocessor::new(agent.input_spec());
    agent.reset();
    let mut compared = Vec::with_capacity(log.entries.len());
    for (k, entry) in log.entries.iter().enumerate() {
        anyhow::ensure!(
            entry.step as usize == k,
            "{}: line {} is step {}, expected step {k}",
            log_path.display(),
            k + 1,
            entry.step
        );
        let path = frames_dir.join(frame_name(entry.step));
        let frame = read_frame(&path)?;
        pre.write(&frame, agent.frame_mut()?)?;
        let d = agent.step()?;
        compared.push(compare(entry, &d, agent.chooser_probs()));
        // What the robot's move did, as the run's agent was told.
        agent.observe(entry.outcome);
    }
    let totals = totals(&compared);
    report(&args, &totals, compared.len())?;
    output::save_png(&picture, &draw(&compared))?;
    outln!("wrote {}", picture.display())?;
    if let Some(path) = &args.json {
        let json = serde_json::json!({
            "run": dir,
            "models": args.models,
            "seed": settings.seed,
            "totals": totals,
            "steps": compared,
            "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
        });
        output::write_whole(path, format!("{json:#}\n").as_bytes())?;
        outln!("wrote {}", path.display())?;
    }
    Ok(())
}

fn read_summary(path: &Path) -> anyhow::Result<serde_json::Value> {
    if std::fs::symlink_metadata(path).is_err() {
        bail!(
            "{}: missing: the run did not finish, and its seed and z rule are in it",
            path.display()
        );
    }
    let text = input::read_text(path, input::TEXT_LIMIT, "a run summary")?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not a JSON run summary", path.display()))
}

/// The run's seed, z rule, action rule and previous-action rule, from its summary.
fn agent_settings(summary: &serde_json::Value, path: &Path) -> anyhow::Result<AgentSettings> {
    let seed = summary
        .get("seed")
        .and_then(|v| v.as_u64())
        .with_context(|| format!("{}: no `seed`", path.display()))?;
    let agent = summary.get("agent").with_context(|| {
        format!(
            "{}: no `agent` (z and action rules): written by a vmsr before replay existed",
            path.display()
        )
    })?;
    let z: ZMode = serde_json::from_value(agent["z"].clone())
        .with_context(|| format!("{}: `agent.z` is not a z rule", path.display()))?;
    let action: ActionMode = serde_json::from_value(agent["action"].clone())
        .with_context(|| format!("{}: `agent.action` is not an action rule", path.display()))?;
    // Absent from summaries written before the rule existed: the paper's, the only one then.
    let prev_action: PrevAction = match agent.get("prev_action") {
        None => PrevAction::Chosen,
        Some(v) => serde_json::from_value(v.clone()).with_context(|| {
            format!(
                "{}: `agent.prev_action` is not \"chosen\" or \"happened\"",
                path.display()
            )
        })?,
    };
    Ok(AgentSettings {
        z,
        action,
        prev_action,
        seed,
    })
}

fn read_frame(path: &Path) -> anyhow::Result<RgbImage> {
    let bytes = input::read_bounded(path, input::IMAGE_LIMIT, "a recorded frame")
        .with_context(|| format!("{}: the run's frame for this step", path.display()))?;
    let image = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .with_context(|| format!("{}: not a PNG frame", path.display()))?;
    Ok(image.to_rgb8())
}

fn compare(
    entry: &StepEntry,
    d: &vmsr_runtime::executor::Decision,
    chooser: Option<&[f32]>,
) -> Compared {
    let affordance_probs_moved = match (entry.affordance_probs.as_deref(), chooser) {
        (Some(a), Some(b)) => Some(largest_change(a, b)),
        _ => None,
    };
    Compared {
        step: entry.step,
        z: (entry.z, d.z),
        action: (
            format!("{:?}", entry.action).to_lowercase(),
            format!("{:?}", d.action).to_lowercase(),
        ),
        action_probs_moved: largest_change(&entry.action_probs, &d.action_probs),
        affordance_probs_moved,
    }
}

/// The totals of a replay.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Totals {
    pub steps: usize,
    pub same_z: usize,
    pub same_action: usize,
    /// The first step where z or the action differs.
    pub first_difference: Option<u32>,
    pub action_probs_moved_max: f32,
    pub action_probs_moved_mean: f32,
    pub affordance_probs_moved_max: Option<f32>,
}

fn totals(c: &[Compared]) -> Totals {
    let n = c.len();
    let moved: Vec<f32> = c.iter().map(|s| s.action_probs_moved).collect();
    Totals {
        steps: n,
        same_z: c.iter().filter(|s| s.z.0 == s.z.1).count(),
        same_action: c.iter().filter(|s| s.action.0 == s.action.1).count(),
        first_difference: c.iter().find(|s| !s.same()).map(|s| s.step),
        action_probs_moved_max: moved.iter().copied().fold(0.0, f32::max),
        action_probs_moved_mean: moved.iter().sum::<f32>() / n.max(1) as f32,
        affordance_probs_moved_max: c
            .iter()
            .filter_map(|s| s.affordance_probs_moved)
            .reduce(f32::max),
    }
}

fn report(args: &Args, t: &Totals, n: usize) -> anyhow::Result<()> {
    let pct = |k: usize| 100.0 * k as f64 / n.max(1) as f64;
    outln!(
        "{} replayed with {}: {} steps",
        args.run_dir.display(),
        args.models.display(),
        t.steps
    )?;
    outln!(
        "same subroutine {} of {} ({:.1} %), same action {} ({:.1} %), first difference: {}",
        t.same_z,
        n,
        pct(t.same_z),
        t.same_action,
        pct(t.same_action),
        t.first_difference
            .map_or_else(|| "none".to_string(), |s| format!("step {s}"))
    )?;
    outln!(
        "action probabilities moved by up to {:.3e} (mean {:.3e}); affordance softmax by up to {}",
        t.action_probs_moved_max,
        t.action_probs_moved_mean,
        t.affordance_probs_moved_max
            .map_or_else(|| "- (no z drawn by α)".to_string(), |m| format!("{m:.3e}"))
    )
}

const WIDTH: i64 = 960;
const MARGIN: i64 = 16;
const BAND: i64 = 28;
const MOVED_H: i64 = 80;
const DIFFERS: Rgb<u8> = INK;
const SAME: Rgb<u8> = Rgb([210, 210, 204]);

/// Four labelled bands over the steps, top to bottom: the run's z and the replay's z (in the
/// run report's colours), the action (grey: the same, black: it differs), and how far π's
/// probabilities moved (bars, full height = 1).
fn draw(c: &[Compared]) -> RgbImage {
    let n = c.len();
    let inner = WIDTH - 2 * MARGIN;
    let height = MARGIN * 2 + 4 * LABEL_H + 3 * (BAND + 8) + MOVED_H;
    let mut img = RgbImage::from_pixel(WIDTH as u32, height as u32, BACKGROUND);
    let column = |px: i64| &c[((px as usize) * n / inner as usize).min(n - 1)];
    let mut y = MARGIN;
    let labels = [
        "SUBROUTINE PER STEP, THE RUN",
        "SUBROUTINE PER STEP, THE REPLAY",
        "ACTION (GREY: THE SAME, BLACK: IT DIFFERS)",
    ];
    for (band, words) in labels.iter().enumerate() {
        text(&mut img, MARGIN, y + 4, words, INK);
        y += LABEL_H;
        for px in 0..inner {
            let s = column(px);
            let colour = match band {
                0 => palette(s.z.0),
                1 => palette(s.z.1),
                _ if s.action.0 == s.action.1 => SAME,
                _ => DIFFERS,
            };
            fill(&mut img, MARGIN + px, y, 1, BAND, colour);
        }
        y += BAND + 8;
    }
    text(
        &mut img,
        MARGIN,
        y + 4,
        "LARGEST CHANGE OF PI'S ACTION PROBABILITIES (FULL HEIGHT: 1)",
        INK,
    );
    y += LABEL_H;
    fill(&mut img, MARGIN, y + MOVED_H, inner, 1, INK);
    for px in 0..inner {
        let moved = column(px).action_probs_moved.clamp(0.0, 1.0);
        let h = (moved * MOVED_H as f32).round() as i64;
        if h > 0 {
            fill(&mut img, MARGIN + px, y + MOVED_H - h, 1, h, INK);
        }
    }
    img
}
