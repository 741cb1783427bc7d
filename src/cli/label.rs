//! `vmsr label INPUT --out FILE.npy [--probs FILE.npy]`: pseudo-label a video with the inverse
//! model ψ. INPUT is a folder of images (sorted by name), an `.npy` u8 [N,H,W,3] video, a video
//! file (mp4, mov, mkv, webm: decoded by ffmpeg, cropped to the trained field of view and
//! aspect, scaled to ψ's size, frames picked by `--fps` or `--every`; the picked frames are
//! written as u8 [N,H,W,3] to `--frames`, so training reads exactly what was labelled), or a
//! walks dataset folder (has `manifest.json`), or a folder of video files: each is decoded as
//! one video file is and cut into episodes of `--steps` moves, and the picked frames are
//! written to `--frames` as a `videos` dataset (manifest and shards, one per video), which
//! training reads as it reads walks. The output is u8 pseudo-actions: [N-1] for a video,
//! [episodes, L] for a dataset or a folder of videos (episodes in shard order); `--probs`
//! writes ψ's softmax as f32 with a trailing axis of 4. Frame pairs go through ψ `--batch` at a
//! time.
//!
//! Inputs are checked before the model runs: an output that is one of the files read (or a
//! file of the dataset being read), or `--out` and `--probs` on one path, is refused. Both
//! outputs are written under temporary names and renamed into place only once both are
//! complete, so a failure leaves neither a half-written file nor new labels beside old
//! probabilities.

use super::arg::count;
use super::output::{self, resolved, same_place};
use anyhow::{bail, ensure, Context};
use npyz::WriterBuilder;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vmsr_runtime::control::Preprocessor;
use vmsr_runtime::executor::{argmax, softmax};
use vmsr_runtime::input::{self, IMAGE_LIMIT};
use vmsr_runtime::nets::{self, Inverse};
use vmsr_runtime::Action;
use vmsr_sim::dataset::{self, Manifest, VideoDataset};
use vmsr_sim::npy::{NpyFile, U8Data};

/// Most frame pairs per ψ call: ψ's input tensors are made at this batch size before the
/// first pair is read.
const MAX_BATCH: u64 = 1024;
/// Largest frame side of an `.npy` video, pixels (frames are resized to the model's input).
const MAX_VIDEO_SIDE: usize = 8192;

#[derive(clap::Args)]
pub struct Args {
    /// A folder of images, an .npy u8 [N,H,W,3] video, a video file (mp4, mov, mkv, webm),
    /// a folder of video files, or a dataset folder.
    pub input: PathBuf,
    /// Where to write the u8 pseudo-actions (.npy); not one of the inputs.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write ψ's softmax probabilities here (.npy f32, trailing axis 4).
    #[arg(long)]
    pub probs: Option<PathBuf>,
    /// Folder holding inverse.onnx.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Frame pairs per ψ call, 1..=1024. tract runs the small shipped CNNs fastest one pair at
    /// a time (measured: 1330 pairs/s at 1, 1070 at 4, 800 at 64, 80x60, one thread), hence 1.
    #[arg(long, default_value_t = 1, value_parser = count::<usize>(MAX_BATCH))]
    pub batch: usize,
    /// A video file: frames picked a second of video (default 3: a person walking covers
    /// about one 0.4 m robot step in a third of a second).
    #[arg(long, value_parser = super::arg::fps, conflicts_with = "every")]
    pub fps: Option<f64>,
    /// A video file: every N-th frame instead (a 30 fps video: 10 is 3 a second).
    #[arg(long, value_parser = count::<u32>(10_000))]
    pub every: Option<u32>,
    /// A video file: its camera's horizontal field of view, degrees (a phone's main camera
    /// filming 16:9 is about 70; check yours). It is cropped to the trained 60.
    #[arg(long, default_value_t = 70.0, value_parser = super::arg::hfov)]
    pub hfov: f32,
    /// A video file: where the picked frames go (u8 [N,H,W,3] at ψ's size); default: --out
    /// with `-frames` before `.npy`. A folder of videos: the folder the `videos` dataset goes
    /// to (new, or one an earlier run wrote); default: --out's name with `-frames`.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// A folder of videos: moves per episode (the walks' 40 by default); the moves left at
    /// the end of each video are dropped.
    #[arg(long, value_parser = count::<usize>(100_000))]
    pub steps: Option<usize>,
}

/// Moves per episode of a folder of videos, as the simulated walks have.
const VIDEO_EPISODE_STEPS: usize = 40;

/// Where a video's picked frames go by default: beside `out`, `-frames` before `.npy`.
fn frames_beside(out: &Path, folder: bool) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or_else(|| "labels".into(), |s| s.to_string_lossy().into_owned());
    let ext = if folder { "" } else { ".npy" };
    out.with_file_name(format!("{stem}-frames{ext}"))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    ensure!(
        (1..=MAX_BATCH as usize).contains(&args.batch),
        "--batch {}: expected 1..={MAX_BATCH}",
        args.batch
    );
    let input = Input::resolve(&args.input)?;
    let model_path = args.models.join(nets::INVERSE_FILE);
    let is_media = matches!(input, Input::Media { .. });
    let is_folder = matches!(input, Input::Videos { .. });
    ensure!(
        is_media
            || is_folder
            || (args.fps.is_none() && args.every.is_none() && args.frames.is_none()),
        "--fps, --every and --frames are for video files; {} is neither one nor a folder of them",
        args.input.display()
    );
    ensure!(
        is_folder || args.steps.is_none(),
        "--steps is for a folder of videos; {} is not one",
        args.input.display()
    );
    let frames_out = (is_media || is_folder).then(|| {
        args.frames
            .clone()
            .unwrap_or_else(|| frames_beside(&args.out, is_folder))
    });
    check_outputs(
        &input,
        &args.models,
        &args.out,
        args.probs.as_deref(),
        frames_out.as_deref().filter(|_| is_media),
    )?;
    if let (true, Some(folder)) = (is_folder, frames_out.as_deref()) {
        for (flag, path) in std::iter::once(("--out", args.out.as_path()))
            .chain(args.probs.as_deref().map(|p| ("--probs", p)))
        {
            let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
            if same_place(parent.unwrap_or(Path::new(".")), folder)? {
                bail!(
                    "{flag} {}: inside the --frames folder {}, which is replaced as a whole \
                     (choose another path)",
                    path.display(),
                    folder.display()
                );
            }
        }
    }
    let pick = match (args.fps, args.every) {
        (_, Some(n)) => super::video::Pick::Every(n),
        (Some(f), None) => super::video::Pick::Fps(f),
        (None, None) => super::video::Pick::Fps(3.0),
    };
    let inverse = Inverse::load(&model_path, args.batch)?;
    let mut labeler = Labeler::new(inverse);
    let started = Instant::now();
    let mut picked = None;
    let mut videos_dataset = None;
    let shape = match &input {
        Input::Dataset { dir, manifest } => label_dataset(dir, manifest, &mut labeler)?,
        Input::Images { paths } => label_images(paths, &mut labeler)?,
        Input::Video { path } => label_npy_video(path, &mut labeler)?,
        Input::Videos { paths } => {
            let folder = frames_out.as_deref().context("the --frames folder")?;
            let steps = args.steps.unwrap_or(VIDEO_EPISODE_STEPS);
            let (ds, shape) = label_videos(paths, folder, steps, pick, args.hfov, &mut labeler)?;
            videos_dataset = Some(ds);
            shape
        }
        Input::Media { path } => {
            let (w, h) = labeler.size();
            let frames = super::video::decode(
                path,
                pick,
                f64::from(args.hfov),
                super::camera::TRAINED_HFOV_DEG,
                (w, h),
            )?;
            ensure!(
                frames.count >= 2,
                "{}: {} frame(s) picked; a pair needs two (a longer video, a higher --fps or a \
                 lower --every)",
                path.display(),
                frames.count
            );
            labeler.push_picked(&frames, frames.count - 1)?;
            let shape = vec![frames.count as u64 - 1];
            picked = Some(frames);
            shape
        }
    };
    let (actions, probs) = labeler.finish()?;
    let seconds = started.elapsed().as_secs_f64();
    let mut outputs = vec![Staged::write(&args.out, &shape, actions.iter().copied())?];
    if let (Some(frames), Some(path)) = (&picked, &frames_out) {
        let shape = [
            frames.count as u64,
            u64::from(frames.height),
            u64::from(frames.width),
            3,
        ];
        outputs.push(Staged::write(path, &shape, frames.data.iter().copied())?);
        outln!(
            "{}: {} frames picked from {}x{}, cropped to {}x{} about the centre ({:.1}° of its \
             {}° across), scaled to {}x{} -> {}",
            args.input.display(),
            frames.count,
            frames.source.0,
            frames.source.1,
            frames.crop.0,
            frames.crop.1,
            frames.shown_hfov,
            args.hfov,
            frames.width,
            frames.height,
            path.display()
        )?;
        let trained = super::camera::TRAINED_HFOV_DEG;
        if frames.shown_hfov < trained - 0.5 {
            eprintln!(
                "warning: the frames show {:.1}° across, not the trained {trained}°: the \
                 video's view is narrower (or, at the models' 4:3, shorter) than the trained \
                 camera's, so things look larger to ψ than they would to the robot",
                frames.shown_hfov
            );
        }
    }
    if let Some(p) = &args.probs {
        let mut prob_shape = shape.clone();
        prob_shape.push(Action::COUNT as u64);
        outputs.push(Staged::write(p, &prob_shape, probs.iter().copied())?);
    }
    // All are complete: only now does any replace what was there.
    if let Some((ds, settings)) = videos_dataset {
        let manifest = ds.finish(settings)?;
        outln!(
            "{} video(s) -> {} episodes of {} moves in {}",
            manifest.buildings.len(),
            manifest.episodes,
            manifest.steps,
            frames_out.as_deref().unwrap_or(Path::new("?")).display()
        )?;
    }
    for staged in outputs {
        staged.commit()?;
    }
    let pairs = actions.len();
    outln!(
        "labelled {pairs} frame pairs in {seconds:.2} s ({:.0} pairs/s) -> {}",
        pairs as f64 / seconds.max(1e-9),
        args.out.display()
    )?;
    Ok(())
}

/// What INPUT is, with the files labelling will read.
enum Input {
    Dataset {
        dir: PathBuf,
        manifest: Manifest,
    },
    Images {
        paths: Vec<PathBuf>,
    },
    Video {
        path: PathBuf,
    },
    /// A video file, decoded by ffmpeg.
    Media {
        path: PathBuf,
    },
    /// A folder of video files, sorted by name.
    Videos {
        paths: Vec<PathBuf>,
    },
}

impl Input {
    fn resolve(path: &Path) -> anyhow::Result<Input> {
        let meta = std::fs::metadata(path)
            .with_context(|| format!("cannot read input {}", path.display()))?;
        if meta.is_dir() {
            if path.join("manifest.json").exists() {
                let manifest = dataset::read_manifest(path)?;
                return Ok(Input::Dataset {
                    dir: path.to_owned(),
                    manifest,
                });
            }
            if path.join("shard-00000.json").exists() {
                bail!(
                    "{}: a dataset folder without manifest.json: not complete (`vmsr dataset \
                     index {}` names what is missing)",
                    path.display(),
                    path.display()
                );
            }
            let videos = listed(path, super::video::is_video)?;
            if !videos.is_empty() {
                ensure!(
                    listed(path, is_image)?.is_empty(),
                    "{}: holds both images and videos; label them from separate folders",
                    path.display()
                );
                return Ok(Input::Videos { paths: videos });
            }
            return Ok(Input::Images {
                paths: image_paths(path)?,
            });
        }
        if path.extension().is_some_and(|e| e == "npy") {
            return Ok(Input::Video {
                path: path.to_owned(),
            });
        }
        if super::video::is_video(path) {
            return Ok(Input::Media {
                path: path.to_owned(),
            });
        }
        bail!(
            "{}: expected a folder of images, an .npy video, a video file ({}) or a dataset \
             folder",
            path.display(),
            super::video::EXTENSIONS.join(", ")
        )
    }

    /// Whether writing `out` would replace a file this input is made of: one of the files
    /// read, or for a dataset any of its own files (manifest, sidecars, shard arrays).
    fn owns(&self, out: &Path) -> anyhow::Result<bool> {
        let any_of = |paths: &mut dyn Iterator<Item = PathBuf>| -> anyhow::Result<bool> {
            for p in paths {
                if same_place(out, &p)? {
                    return Ok(true);
                }
            }
            Ok(false)
        };
        match self {
            Input::Video { path } | Input::Media { path } => same_place(out, path),
            Input::Images { paths } | Input::Videos { paths } => any_of(&mut paths.iter().cloned()),
            Input::Dataset { dir, manifest } => {
                let read = std::iter::once(dir.join("manifest.json")).chain(
                    manifest
                        .shards
                        .iter()
                        .map(|s| dir.join(format!("{}-frames.npy", s.name))),
                );
                if any_of(&mut read.into_iter())? {
                    return Ok(true);
                }
                // Any other file of the dataset's own: its sidecars and other shard arrays.
                let (Some(parent), Some(name)) = (out.parent(), out.file_name()) else {
                    return Ok(false);
                };
                let parent = if parent.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    parent
                };
                let name = name.to_string_lossy();
                let shard_file = manifest.shards.iter().any(|s| {
                    name.strip_prefix(s.name.as_str())
                        .is_some_and(|rest| rest.starts_with(['-', '.']))
                });
                Ok(shard_file && same_place(parent, dir)?)
            }
        }
    }
}

/// Refuses outputs that would destroy an input (the input's files, the model folder), two
/// outputs on one path, outputs that exist and are not regular files (a device, a FIFO, a
/// link), and outputs that are folders or in folders that do not exist, before any work.
fn check_outputs(
    input: &Input,
    models: &Path,
    out: &Path,
    probs: Option<&Path>,
    frames: Option<&Path>,
) -> anyhow::Result<()> {
    let mut outputs = output::Outputs::new(
        output::Inputs::new()
            .file(&models.join(nets::INVERSE_FILE))
            .folder(models),
    );
    let named = std::iter::once(("--out", out))
        .chain(probs.map(|p| ("--probs", p)))
        .chain(frames.map(|p| ("--frames", p)));
    for (flag, path) in named {
        if path.is_dir() {
            bail!(
                "{flag} {}: is a folder, expected a file name",
                path.display()
            );
        }
        resolved(path).map_err(|e| anyhow::anyhow!("{flag} {e:#}"))?;
        if input.owns(path)? {
            bail!(
                "{flag} {}: is one of the input's files; writing it would destroy the input \
                 (choose another path)",
                path.display()
            );
        }
        outputs.file(flag, path)?;
    }
    Ok(())
}

/// Batches frame pairs through ψ and collects argmax actions and probabilities.
struct Labeler {
    inverse: Inverse,
    preprocessor: Preprocessor,
    frame_len: usize,
    pending: usize,
    actions: Vec<u8>,
    probs: Vec<f32>,
}

impl Labeler {
    fn new(inverse: Inverse) -> Labeler {
        let spec = inverse.model().contract().input;
        Labeler {
            preprocessor: Preprocessor::new(spec),
            frame_len: 3 * spec.width * spec.height,
            inverse,
            pending: 0,
            actions: Vec::new(),
            probs: Vec::new(),
        }
    }

    /// ψ's input size (width, height).
    fn size(&self) -> (u32, u32) {
        let spec = self.inverse.model().contract().input;
        (spec.width as u32, spec.height as u32)
    }

    /// Queues the pair (a → b) of raw RGB frames; runs ψ when the batch is full.
    fn push(&mut self, a: &[u8], b: &[u8], width: u32, height: u32) -> anyhow::Result<()> {
        let row = self.pending * self.frame_len..(self.pending + 1) * self.frame_len;
        let obs_t = self
            .inverse
            .obs_t_mut()?
            .get_mut(row.clone())
            .context("ψ's input is smaller than its batch")?;
        self.preprocessor.write_rgb(a, width, height, obs_t)?;
        let obs_next = self
            .inverse
            .obs_next_mut()?
            .get_mut(row)
            .context("ψ's input is smaller than its batch")?;
        self.preprocessor.write_rgb(b, width, height, obs_next)?;
        self.pending += 1;
        if self.pending == self.inverse.model().batch() {
            self.flush()?;
        }
        Ok(())
    }

    /// Queues the first `pairs` consecutive pairs of a video's picked frames.
    fn push_picked(&mut self, frames: &super::video::Frames, pairs: usize) -> anyhow::Result<()> {
        let (w, h) = (frames.width, frames.height);
        let len = 3 * w as usize * h as usize;
        for k in 1..=pairs {
            let (a, b) = (
                &frames.data[(k - 1) * len..k * len],
                &frames.data[k * len..(k + 1) * len],
            );
            self.push(a, b, w, h)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        if self.pending == 0 {
            return Ok(());
        }
        let logits = self.inverse.run()?;
        let mut p = [0f32; Action::COUNT];
        for row in logits.chunks_exact(Action::COUNT).take(self.pending) {
            softmax(row, &mut p);
            self.actions.push(argmax(&p) as u8);
            self.probs.extend_from_slice(&p);
        }
        self.pending = 0;
        Ok(())
    }

    fn finish(mut self) -> anyhow::Result<(Vec<u8>, Vec<f32>)> {
        self.flush()?;
        Ok((self.actions, self.probs))
    }
}

/// Labels every (frame, next frame) pair of `count` episodes of `frames + 1` frames each,
/// reading one frame at a time.
fn label_episodes(
    data: &mut U8Data,
    path: &Path,
    (episodes, frames): (usize, usize),
    (width, height): (u32, u32),
    labeler: &mut Labeler,
) -> anyhow::Result<()> {
    let frame_len = width as usize * height as usize * 3;
    let mut prev = vec![0u8; frame_len];
    let mut next = vec![0u8; frame_len];
    let mut read = |buf: &mut [u8]| {
        data.read_exact(buf)
            .with_context(|| format!("cannot read {} (cut short while reading?)", path.display()))
    };
    for _ in 0..episodes {
        read(&mut prev)?;
        for _ in 1..frames {
            read(&mut next)?;
            labeler.push(&prev, &next, width, height)?;
            std::mem::swap(&mut prev, &mut next);
        }
    }
    Ok(())
}

fn label_dataset(dir: &Path, m: &Manifest, labeler: &mut Labeler) -> anyhow::Result<Vec<u64>> {
    let (h, w) = (m.image.height, m.image.width);
    for shard in &m.shards {
        let path = dir.join(format!("{}-frames.npy", shard.name));
        let npy = NpyFile::open(&path)?;
        let expected = m.frames_shape(shard);
        ensure!(
            npy.header.shape == expected,
            "{}: shape {:?}, expected {expected:?} (manifest: {} episodes, {} steps, {w}x{h})",
            path.display(),
            npy.header.shape,
            shard.episodes,
            m.steps
        );
        let mut data = npy.u8_data()?;
        label_episodes(
            &mut data,
            &path,
            (shard.episodes, m.steps + 1),
            (w, h),
            labeler,
        )?;
    }
    Ok(vec![m.episodes as u64, m.steps as u64])
}

fn label_npy_video(path: &Path, labeler: &mut Labeler) -> anyhow::Result<Vec<u64>> {
    let npy = NpyFile::open(path)?;
    let shape = npy.header.shape.clone();
    let sane = |d: usize| (1..=MAX_VIDEO_SIDE).contains(&d);
    ensure!(
        shape.len() == 4 && shape[3] == 3 && shape[0] >= 2 && sane(shape[1]) && sane(shape[2]),
        "{}: shape {shape:?}, expected u8 [N,H,W,3] with N >= 2 and sides of 1..={MAX_VIDEO_SIDE}",
        path.display()
    );
    let (n, h, w) = (shape[0], shape[1] as u32, shape[2] as u32);
    let mut data = npy.u8_data()?;
    label_episodes(&mut data, path, (1, n), (w, h), labeler)?;
    Ok(vec![n as u64 - 1])
}

/// The files of a folder that `keep` picks (by name), sorted by name.
fn listed(dir: &Path, keep: fn(&Path) -> bool) -> anyhow::Result<Vec<PathBuf>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| keep(p))
        .collect();
    paths.sort();
    Ok(paths)
}

/// An image file by its extension (png, jpg, jpeg).
fn is_image(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

/// Labels each video of a folder in episodes of `steps` moves, its picked frames added to a
/// `videos` dataset at `folder` (finished by the caller, once the labels are staged); the
/// dataset, how its frames were picked, and the labels' shape [episodes, steps].
fn label_videos(
    paths: &[PathBuf],
    folder: &Path,
    steps: usize,
    pick: super::video::Pick,
    hfov: f32,
    labeler: &mut Labeler,
) -> anyhow::Result<((VideoDataset, serde_json::Value), Vec<u64>)> {
    let (w, h) = labeler.size();
    let mut ds = VideoDataset::create(folder, w, h, steps)?;
    let trained = super::camera::TRAINED_HFOV_DEG;
    let mut shown = Vec::new();
    for path in paths {
        let frames = super::video::decode(path, pick, f64::from(hfov), trained, (w, h))?;
        let episodes = ds.episodes_in(frames.count);
        // Episodes share their boundary frames: their pairs are the video's first ones.
        labeler.push_picked(&frames, episodes * steps)?;
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        ds.add_video(&name, &frames.data, frames.count)?;
        if episodes == 0 {
            eprintln!(
                "warning: {}: {} frames picked, fewer than one episode of {steps} moves needs; \
                 left out",
                path.display(),
                frames.count
            );
        } else {
            outln!(
                "{}: {} frames picked from {}x{} ({:.1}° across) -> {episodes} episode(s), {} \
                 move(s) left over",
                path.display(),
                frames.count,
                frames.source.0,
                frames.source.1,
                frames.shown_hfov,
                (frames.count - 1) - episodes * steps
            )?;
        }
        shown.push(frames.shown_hfov);
    }
    let pick_text = match pick {
        super::video::Pick::Fps(f) => format!("{f} frames a second"),
        super::video::Pick::Every(n) => format!("every {n}th decoded frame"),
    };
    let settings = serde_json::json!({
        "source": "video files, labelled by `vmsr label FOLDER`",
        "pick": pick_text,
        "video_hfov_deg": hfov,
        "trained_hfov_deg": trained,
        "shown_hfov_deg": shown,
        "crop": "about the centre, at the models' aspect, then scaled (never stretched)",
        "episodes": "consecutive runs of `steps` moves of one video, sharing their boundary frame; \
                     the moves left at a video's end are dropped",
        "origin": "per episode: the video's index in `buildings`, its first picked frame",
    });
    let shape = vec![ds.episodes() as u64, steps as u64];
    Ok(((ds, settings), shape))
}

/// The images of a folder, sorted by name.
fn image_paths(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let paths = listed(dir, is_image)?;
    ensure!(
        paths.len() >= 2,
        "{}: found {} images (png/jpg), need at least 2",
        dir.display(),
        paths.len()
    );
    Ok(paths)
}

/// One image, read through the bounded reader (a FIFO or device named `x.png` is refused) and
/// decoded under the image crate's default memory limits.
fn load_image(p: &Path) -> anyhow::Result<image::RgbImage> {
    // The error's message already states its cause: kept as text so it is printed once.
    let bytes =
        input::read_bounded(p, IMAGE_LIMIT, "an image").map_err(|e| anyhow::anyhow!("{e}"))?;
    let decoded = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .with_context(|| format!("cannot read image {}", p.display()))?
        .decode()
        .with_context(|| format!("cannot decode image {}", p.display()))?;
    Ok(decoded.to_rgb8())
}

fn label_images(paths: &[PathBuf], labeler: &mut Labeler) -> anyhow::Result<Vec<u64>> {
    let Some((first, rest)) = paths.split_first() else {
        bail!("no images to label");
    };
    let mut prev = load_image(first)?;
    for p in rest {
        let next = load_image(p)?;
        // Pairs of different sizes are each resized to the model's size.
        if prev.dimensions() == next.dimensions() {
            labeler.push(prev.as_raw(), next.as_raw(), next.width(), next.height())?;
        } else {
            let resized = image::imageops::resize(
                &prev,
                next.width(),
                next.height(),
                image::imageops::FilterType::Triangle,
            );
            labeler.push(resized.as_raw(), next.as_raw(), next.width(), next.height())?;
        }
        prev = next;
    }
    Ok(vec![paths.len() as u64 - 1])
}

/// An output written in full under a hidden temporary name beside its destination; removed on
/// drop unless committed (every error path, a panic included).
struct Staged {
    temp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

impl Staged {
    fn write<T: npyz::AutoSerialize>(
        dest: &Path,
        shape: &[u64],
        values: impl IntoIterator<Item = T>,
    ) -> anyhow::Result<Staged> {
        let temp = output::temp_beside(dest)?;
        output::remove_stale_temps(dest);
        let staged = Staged {
            temp,
            dest: dest.to_owned(),
            committed: false,
        };
        let write = || -> std::io::Result<()> {
            let file = output::create_fresh(&staged.temp)?;
            let mut w = npyz::WriteOptions::new()
                .default_dtype()
                .shape(shape)
                .writer(BufWriter::new(file))
                .begin_nd()?;
            w.extend(values)?;
            w.finish()
        };
        write().with_context(|| format!("cannot write {}", dest.display()))?;
        Ok(staged)
    }

    fn commit(mut self) -> anyhow::Result<()> {
        output::commit(&self.temp, &self.dest)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}
