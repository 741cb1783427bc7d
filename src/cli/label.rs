//! `vmsr label INPUT --out FILE.npy [--probs FILE.npy]`: pseudo-label a video with the inverse
//! model ψ. INPUT is a folder of images (sorted by name), an `.npy` u8 [N,H,W,3] video, or a
//! walks dataset folder (has `manifest.json`). The output is u8 pseudo-actions: [N-1] for a
//! video, [episodes, L] for a dataset (episodes in manifest shard order); `--probs` writes
//! ψ's softmax as f32 with a trailing axis of 4. Frame pairs go through ψ `--batch` at a time.

use anyhow::{bail, ensure, Context};
use npyz::WriterBuilder;
use serde::Deserialize;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vmsr_runtime::control::Preprocessor;
use vmsr_runtime::executor::{argmax, softmax};
use vmsr_runtime::nets::{self, Inverse};
use vmsr_runtime::Action;

#[derive(clap::Args)]
pub struct Args {
    /// A folder of images, an .npy u8 [N,H,W,3] video, or a walks dataset folder.
    pub input: PathBuf,
    /// Where to write the u8 pseudo-actions (.npy).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write ψ's softmax probabilities here (.npy f32, trailing axis 4).
    #[arg(long)]
    pub probs: Option<PathBuf>,
    /// Folder holding inverse.onnx.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Frame pairs per ψ call. tract runs the small shipped CNNs fastest one pair at a time
    /// (measured: 1330 pairs/s at 1, 1070 at 4, 800 at 64, 80x60, one thread), hence 1.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    ensure!(args.batch >= 1, "--batch must be at least 1");
    let model_path = args.models.join(nets::INVERSE_FILE);
    let inverse = Inverse::load(&model_path, args.batch)?;
    let mut labeler = Labeler::new(inverse);
    let started = Instant::now();
    let shape = if args.input.join("manifest.json").is_file() {
        label_dataset(&args.input, &mut labeler)?
    } else if args.input.is_dir() {
        label_image_folder(&args.input, &mut labeler)?
    } else if args.input.extension().is_some_and(|e| e == "npy") {
        label_npy_video(&args.input, &mut labeler)?
    } else {
        bail!(
            "{}: expected a folder of images, an .npy video or a dataset folder",
            args.input.display()
        );
    };
    let (actions, probs) = labeler.finish()?;
    let seconds = started.elapsed().as_secs_f64();
    write_npy(&args.out, &shape, actions.iter().copied())?;
    if let Some(p) = &args.probs {
        let mut prob_shape = shape.clone();
        prob_shape.push(Action::COUNT as u64);
        write_npy(p, &prob_shape, probs.iter().copied())?;
    }
    let pairs = actions.len();
    println!(
        "labelled {pairs} frame pairs in {seconds:.2} s ({:.0} pairs/s) -> {}",
        pairs as f64 / seconds.max(1e-9),
        args.out.display()
    );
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

    /// Queues the pair (a → b) of raw RGB frames; runs ψ when the batch is full.
    fn push(&mut self, a: &[u8], b: &[u8], width: u32, height: u32) -> anyhow::Result<()> {
        let row = self.pending * self.frame_len..(self.pending + 1) * self.frame_len;
        self.preprocessor.write_rgb(
            a,
            width,
            height,
            &mut self.inverse.obs_t_mut()?[row.clone()],
        )?;
        self.preprocessor
            .write_rgb(b, width, height, &mut self.inverse.obs_next_mut()?[row])?;
        self.pending += 1;
        if self.pending == self.inverse.model().batch() {
            self.flush()?;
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

/// The parts of a dataset `manifest.json` labelling needs (other keys are ignored).
#[derive(Deserialize)]
struct Manifest {
    format: String,
    version: u32,
    kind: String,
    image: ImageSize,
    steps: u64,
    episodes: u64,
    shards: Vec<ShardEntry>,
}

#[derive(Deserialize)]
struct ImageSize {
    height: u64,
    width: u64,
}

#[derive(Deserialize)]
struct ShardEntry {
    name: String,
    episodes: u64,
}

fn label_dataset(dir: &Path, labeler: &mut Labeler) -> anyhow::Result<Vec<u64>> {
    let manifest_path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&manifest_path)
        .with_context(|| format!("cannot read {}", manifest_path.display()))?;
    let m: Manifest = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a vmsr dataset manifest", manifest_path.display()))?;
    ensure!(
        m.format == "vmsr-dataset" && m.version == 1,
        "{}: format `{}` version {}, expected `vmsr-dataset` version 1",
        manifest_path.display(),
        m.format,
        m.version
    );
    ensure!(
        m.kind == "walks" || m.kind == "interact",
        "{}: kind `{}`, expected `walks` or `interact`",
        manifest_path.display(),
        m.kind
    );
    let listed: u64 = m.shards.iter().map(|s| s.episodes).sum();
    ensure!(
        listed == m.episodes,
        "{}: shards hold {listed} episodes, `episodes` says {}",
        manifest_path.display(),
        m.episodes
    );
    let (h, w, steps) = (m.image.height, m.image.width, m.steps);
    for shard in &m.shards {
        let path = dir.join(format!("{}-frames.npy", shard.name));
        let (shape, frames) = read_u8_npy(&path)?;
        let expected = [shard.episodes, steps + 1, h, w, 3];
        ensure!(
            shape == expected,
            "{}: shape {shape:?}, expected {expected:?} (manifest: {} episodes, {steps} steps, {w}x{h})",
            path.display(),
            shard.episodes
        );
        let frame_len = (h * w * 3) as usize;
        for episode in frames.chunks_exact(frame_len * (steps as usize + 1)) {
            for pair in 0..steps as usize {
                let a = &episode[pair * frame_len..(pair + 1) * frame_len];
                let b = &episode[(pair + 1) * frame_len..(pair + 2) * frame_len];
                labeler.push(a, b, w as u32, h as u32)?;
            }
        }
    }
    Ok(vec![m.episodes, steps])
}

fn label_npy_video(path: &Path, labeler: &mut Labeler) -> anyhow::Result<Vec<u64>> {
    let (shape, frames) = read_u8_npy(path)?;
    ensure!(
        shape.len() == 4 && shape[3] == 3 && shape[0] >= 2 && shape[1] > 0 && shape[2] > 0,
        "{}: shape {shape:?}, expected u8 [N,H,W,3] with N >= 2",
        path.display()
    );
    let (n, h, w) = (shape[0] as usize, shape[1] as u32, shape[2] as u32);
    let frame_len = (h * w * 3) as usize;
    for i in 0..n - 1 {
        let a = &frames[i * frame_len..(i + 1) * frame_len];
        let b = &frames[(i + 1) * frame_len..(i + 2) * frame_len];
        labeler.push(a, b, w, h)?;
    }
    Ok(vec![n as u64 - 1])
}

fn label_image_folder(dir: &Path, labeler: &mut Labeler) -> anyhow::Result<Vec<u64>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    paths.sort();
    ensure!(
        paths.len() >= 2,
        "{}: found {} images (png/jpg), need at least 2",
        dir.display(),
        paths.len()
    );
    let load = |p: &Path| -> anyhow::Result<image::RgbImage> {
        Ok(image::open(p)
            .with_context(|| format!("cannot read image {}", p.display()))?
            .to_rgb8())
    };
    let mut prev = load(&paths[0])?;
    for p in &paths[1..] {
        let next = load(p)?;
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

/// Reads a u8 .npy file whole: (shape, values).
fn read_u8_npy(path: &Path) -> anyhow::Result<(Vec<u64>, Vec<u8>)> {
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let npy = npyz::NpyFile::new(BufReader::new(file))
        .with_context(|| format!("{}: not a readable .npy file", path.display()))?;
    let shape = npy.shape().to_vec();
    let dtype = npy.dtype();
    let values: Vec<u8> = npy.into_vec().with_context(|| {
        format!(
            "{}: cannot read as u8 (dtype {dtype:?}, shape {shape:?}; truncated?)",
            path.display()
        )
    })?;
    Ok((shape, values))
}

/// Writes an .npy file via a temporary name, so a reader never sees half a file.
fn write_npy<T: npyz::AutoSerialize>(
    path: &Path,
    shape: &[u64],
    values: impl IntoIterator<Item = T>,
) -> anyhow::Result<()> {
    let tmp = path.with_extension("npy.tmp");
    let write = || -> std::io::Result<()> {
        let file = std::fs::File::create(&tmp)?;
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(BufWriter::new(file))
            .begin_nd()?;
        w.extend(values)?;
        w.finish()
    };
    write().with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
