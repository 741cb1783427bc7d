//! Datasets for the training tools: random interaction (`interact`, for the inverse model ψ)
//! and expert walks (`walks`, the egocentric "videos"), written as `.npy` shards plus a JSON
//! manifest that numpy reads memory-mapped (the "Dataset format" contract).
//!
//! Sharding. A dataset is cut into shards of `per_shard` episodes. Every random choice of an
//! episode comes from a seed derived from (dataset seed, shard index, episode index), so any
//! split of the shards over processes (`--shard i/n`: process i makes shards k with
//! k % n == i) or threads (`--jobs`) gives the same bytes as one process making all of them.
//!
//! Crash safety. A shard's arrays are written under temporary names (leading dot, `.partial`),
//! synced, renamed into place, and only then is its `<name>.json` sidecar written (again via a
//! temporary name). A shard counts as done only when its sidecar is there and describes the
//! same dataset. `manifest.json` is written last, atomically, by whichever process finds every
//! shard done, so a folder with a manifest always holds a whole dataset. A rerun skips shards
//! already done, so an interrupted run resumes.
//!
//! Files we did not write are checked before they are trusted. A shard is done only if every
//! array's `.npy` header (dtype, order, shape) and size on disk match what its sidecar
//! records and the spec implies: a truncated shard is remade on resume and refused by
//! `index`. Before anything is written, every sidecar already in the folder must describe this
//! dataset (else the run is refused, naming the setting that differs, unless `--force`).
//! Temporary files of writers that are gone (a killed run) are removed on the next run and
//! when the manifest is written. Manifests are read bounded and checked field by field
//! ([`Manifest::check`]): shard names are plain file names, sizes are non-zero and bounded.

use crate::error::SimError;
use crate::expert::{
    sample_video_camera, ExpertPlanner, ExpertSettings, VIDEO_CAMERA_HEIGHT_M,
    VIDEO_CAMERA_PITCH_DEG, VIDEO_STEPS_M, VIDEO_TURNS_DEG,
};
use crate::npy::{NpyFile, NpyFileError};
use crate::render::{CameraModel, RenderError, Renderer};
use crate::robot::{random_free_pose, SimRobot};
use crate::splits;
use crate::style::Style;
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::hash_map::Entry;
use std::collections::HashMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use vmsr_runtime::action::Action;
use vmsr_runtime::config::RobotConfig;
use vmsr_runtime::hal::{Base, Outcome};
use vmsr_runtime::input::{self, InputError};
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;
pub(crate) use vmsr_runtime::shards::MANIFEST;
use vmsr_runtime::shards::{self, shape_text, write_json_atomically, FormatError, NpyOut};
pub use vmsr_runtime::shards::{
    shard_name, DatasetKind, ImageSize, Manifest, ShardEntry, MAX_EPISODES, MAX_IMAGE_SIDE,
    MAX_SHARDS, MAX_STEPS,
};

/// Robot disc radius for interaction episodes and the expert, metres.
pub const ROBOT_RADIUS_M: f32 = 0.18;
/// Interaction step lengths, metres (paper Table A1, first row).
pub const INTERACT_STEPS_M: [f32; 3] = [0.2, 0.5, 0.8];
/// Interaction turn angles, degrees (paper Table A1, first row).
pub const INTERACT_TURNS_DEG: [f32; 3] = [36.0, 24.0, 18.0];
/// Interaction camera height range, metres.
pub const INTERACT_CAMERA_HEIGHT_M: (f32, f32) = (0.9, 1.5);
/// Interaction camera elevation range, degrees.
pub const INTERACT_CAMERA_PITCH_DEG: (f32, f32) = (-25.0, 5.0);
/// The actions random interaction draws from, uniformly.
pub const INTERACT_ACTIONS: [Action; 3] = Action::MOVES;

/// Most frame bytes one episode may take: an episode is held in memory while it is made.
pub const MAX_EPISODE_FRAME_BYTES: u64 = 1 << 30;
/// Most worker threads (`--jobs`): more than any machine here has cores, and few enough that
/// starting them cannot exhaust the process.
pub const MAX_JOBS: usize = 256;

mod videos;
pub use videos::VideoDataset;

const PREVIEW: &str = "preview.png";
/// Frames of the first episode shown side by side in `preview.png`.
const PREVIEW_FRAMES: usize = 6;

/// Why a dataset could not be made or indexed. Each names the file or setting at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error(transparent)]
    Camera(#[from] RenderError),
    #[error("setting `{key}` = {value}: {expected}")]
    Setting {
        key: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("cannot create output folder {path}")]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot read {path}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A bounded read refused (FIFO, device, oversized); its message names the file and cause.
    #[error("{0}")]
    Input(InputError),
    /// A shard array that does not match its recorded shape; the message names the file.
    #[error("{0}")]
    Npy(NpyFileError),
    #[error("{dir}: {what}")]
    Folder { dir: PathBuf, what: &'static str },
    #[error(
        "{dir} holds no finished dataset shards (no shard-00000.json, nor any other shard's \
         sidecar); make them with `vmsr dataset interact|walks --out {dir}`"
    )]
    NoShards { dir: PathBuf },
    /// `problem` names the file (`path`) itself.
    #[error(
        "{problem}; the shard is damaged: rerun the command that made it (it remakes damaged \
         shards)"
    )]
    Damaged { path: PathBuf, problem: String },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error(
        "{dir} already holds a complete dataset ({MANIFEST}); pass --force to replace it or \
         choose another folder"
    )]
    AlreadyComplete { dir: PathBuf },
    #[error(
        "{path} belongs to a different dataset ({difference}); pass --force to replace it or \
         choose another folder"
    )]
    Mismatch { path: PathBuf, difference: String },
    #[error(
        "not enough free space in {dir}: these shards need about {needed_mb} MB, {free_mb} MB \
         are free"
    )]
    NoSpace {
        dir: PathBuf,
        needed_mb: u64,
        free_mb: u64,
    },
    #[error("{dir}: shards not done yet: {missing}")]
    Incomplete { dir: PathBuf, missing: String },
    #[error("{building}, shard {shard}, episode {episode}")]
    Episode {
        building: String,
        shard: usize,
        episode: usize,
        source: SimError,
    },
    #[error("cannot start {jobs} worker threads: {message}")]
    Threads { jobs: usize, message: String },
}

/// Everything that decides a dataset's bytes. Two runs with equal specs write equal files.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSpec {
    pub kind: DatasetKind,
    pub split: String,
    pub seed: u64,
    /// Interaction starts or walk clips.
    pub episodes: usize,
    /// Actions per episode, L (an episode has L + 1 frames).
    pub steps: usize,
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f32,
    pub per_shard: usize,
    /// Walks only: the walker's [`ExpertSettings::approach_rate`]. Left out of the JSON at 0,
    /// so datasets made before it existed read (and index) as they were.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub approach_rate: f32,
    /// Walks only: the walker's [`ExpertSettings::recovery_rate`]; left out at 0 likewise.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub recovery_rate: f32,
    /// Domain randomisation: each episode in a look drawn by [`Style::sample`], its field of
    /// view jittered by up to [`RANDOMISE_HFOV_DEG`]. Left out of the JSON when off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub randomise: bool,
}

/// How far a randomised episode's horizontal field of view strays from the spec's, degrees.
pub const RANDOMISE_HFOV_DEG: f32 = 4.0;
/// Mixed into an episode's seed for its look, so plain datasets keep their bytes.
const STYLE_SALT: u64 = 0x57_71_E5;

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

impl DatasetSpec {
    /// Range checks that name the setting.
    pub fn validate(&self) -> Result<(), DatasetError> {
        let check = |ok: bool, key, value: String, expected| {
            if ok {
                Ok(())
            } else {
                Err(DatasetError::Setting {
                    key,
                    value,
                    expected,
                })
            }
        };
        check(
            self.kind != DatasetKind::Videos,
            "kind",
            "videos".into(),
            "a videos dataset is made from video files by `vmsr label FOLDER`, not generated",
        )?;
        splits::buildings_in(&self.split)?;
        check(
            (1..=MAX_EPISODES).contains(&self.episodes),
            "episodes",
            self.episodes.to_string(),
            "expected 1..=10000000 episodes",
        )?;
        check(
            (1..=MAX_STEPS).contains(&self.steps),
            "steps",
            self.steps.to_string(),
            "expected 1..=100000 steps per episode",
        )?;
        check(
            (8..=4096).contains(&self.width),
            "width",
            self.width.to_string(),
            "expected 8..=4096 pixels",
        )?;
        check(
            (8..=4096).contains(&self.height),
            "height",
            self.height.to_string(),
            "expected 8..=4096 pixels",
        )?;
        check(
            (10.0..=170.0).contains(&self.hfov_deg),
            "hfov",
            self.hfov_deg.to_string(),
            "expected 10..=170 degrees",
        )?;
        check(
            (1..=1_000_000).contains(&self.per_shard),
            "per-shard",
            self.per_shard.to_string(),
            "expected 1..=1000000 episodes per shard",
        )?;
        check(
            (0.0..=1.0).contains(&self.approach_rate)
                && (self.approach_rate == 0.0 || self.kind == DatasetKind::Walks),
            "approach-rate",
            self.approach_rate.to_string(),
            "expected a chance per move, 0 to 1, and only for walks",
        )?;
        check(
            (0.0..=1.0).contains(&self.recovery_rate)
                && (self.recovery_rate == 0.0 || self.kind == DatasetKind::Walks),
            "recovery-rate",
            self.recovery_rate.to_string(),
            "expected a chance per walk, 0 to 1, and only for walks",
        )?;
        check(
            self.shard_count() <= MAX_SHARDS,
            "per-shard",
            self.per_shard.to_string(),
            "too few episodes per shard: at most 100000 shards (raise --per-shard)",
        )?;
        let frame_bytes = (self.steps as u64 + 1) * self.width as u64 * self.height as u64 * 3;
        check(
            frame_bytes <= MAX_EPISODE_FRAME_BYTES,
            "steps",
            format!(
                "{} at {}x{} ({} MB of frames per episode)",
                self.steps,
                self.width,
                self.height,
                frame_bytes >> 20
            ),
            "an episode is held in memory: at most 1024 MB of frames per episode",
        )
    }

    pub fn shard_count(&self) -> usize {
        self.episodes.div_ceil(self.per_shard.max(1))
    }

    /// Episodes in shard `k` (the last shard may be short).
    pub fn shard_episodes(&self, k: usize) -> usize {
        self.per_shard
            .min(self.episodes.saturating_sub(k * self.per_shard))
    }

    /// Bytes one episode takes on disk (all arrays).
    pub fn episode_bytes(&self) -> u64 {
        let frames = (self.steps as u64 + 1) * self.width as u64 * self.height as u64 * 3;
        let poses = (self.steps as u64 + 1) * 12;
        let per_step = match self.kind {
            DatasetKind::Interact => 2,
            DatasetKind::Walks => 1 + 8,
            DatasetKind::Videos => 0,
        };
        frames + poses + 8 + per_step * self.steps as u64
    }

    /// The `settings` object of the manifest: how episodes were drawn.
    fn settings(&self) -> serde_json::Value {
        let common = serde_json::json!({
            "hfov_deg": tidy(self.hfov_deg),
            "robot_radius_m": tidy(ROBOT_RADIUS_M),
            "per_shard": self.per_shard,
            "building_order": "round robin over the split's buildings by episode index",
            "episode_seed": "splitmix64 of (dataset seed, shard index, episode index)",
        });
        let specific = match self.kind {
            DatasetKind::Interact => serde_json::json!({
                "step_m_choices": INTERACT_STEPS_M.map(tidy),
                "turn_deg_choices": INTERACT_TURNS_DEG.map(tidy),
                "camera_height_m_range": [tidy(INTERACT_CAMERA_HEIGHT_M.0), tidy(INTERACT_CAMERA_HEIGHT_M.1)],
                "camera_pitch_deg_range": [tidy(INTERACT_CAMERA_PITCH_DEG.0), tidy(INTERACT_CAMERA_PITCH_DEG.1)],
                "robot_drawn": "step, turn, camera height and pitch per episode",
                "actions": "uniform over left, right, forward",
                "start": "uniform random free pose",
                "actuation_noise": 0.0,
            }),
            DatasetKind::Walks => serde_json::json!({
                "expert_step_m_choices": VIDEO_STEPS_M.map(tidy),
                "expert_turn_deg_choices": VIDEO_TURNS_DEG.map(tidy),
                "expert_drawn": "step and turn per (shard, building), as the paper fixes them per video collection",
                "camera_height_m_range": [tidy(VIDEO_CAMERA_HEIGHT_M.0), tidy(VIDEO_CAMERA_HEIGHT_M.1)],
                "camera_pitch_deg_range": [tidy(VIDEO_CAMERA_PITCH_DEG.0), tidy(VIDEO_CAMERA_PITCH_DEG.1)],
                "camera_drawn": "per walk",
            }),
            DatasetKind::Videos => serde_json::json!({}),
        };
        let mut all = common;
        if let (Some(a), Some(b)) = (all.as_object_mut(), specific.as_object()) {
            a.extend(b.clone());
            if self.approach_rate > 0.0 {
                a.insert(
                    "approach_rate".into(),
                    serde_json::json!(tidy(self.approach_rate)),
                );
            }
            if self.recovery_rate > 0.0 {
                a.insert(
                    "recovery_rate".into(),
                    serde_json::json!(tidy(self.recovery_rate)),
                );
            }
            if self.randomise {
                a.insert(
                    "randomise".into(),
                    serde_json::json!(format!(
                        "per episode: a look drawn by vmsr_sim::style::Style::sample (colours, \
                         floor and wall textures, light, white balance, noise, blur) and the \
                         field of view within {RANDOMISE_HFOV_DEG} degrees of hfov_deg"
                    )),
                );
            }
        }
        all
    }
}

/// An f32 as the f64 with the same shortest decimal form, so the manifest says 0.8, not
/// 0.800000011920929.
fn tidy(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

/// Which shards this process makes: those `k` with `k % count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShardSelection {
    pub index: usize,
    pub count: usize,
}

impl ShardSelection {
    pub const ALL: ShardSelection = ShardSelection { index: 0, count: 1 };

    pub fn includes(&self, shard: usize) -> bool {
        shard % self.count == self.index
    }
}

impl std::str::FromStr for ShardSelection {
    type Err = String;
    /// `i/n` with `0 <= i < n`.
    fn from_str(s: &str) -> Result<ShardSelection, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}`: expected i/n, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("`{s}`: `{i}` is not a shard index"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("`{s}`: `{n}` is not a shard count"))?;
        if count == 0 || index >= count {
            return Err(format!("`{s}`: expected 0 <= i < n"));
        }
        Ok(ShardSelection { index, count })
    }
}

/// How this process runs.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub shards: ShardSelection,
    /// Worker threads; 0 = all cores.
    pub jobs: usize,
    /// Replace a complete dataset or shards of a different one.
    pub force: bool,
    /// Show a progress bar on stderr (it hides itself when stderr is not a terminal).
    pub progress: bool,
}

/// What one run did.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    pub shards_written: usize,
    /// Shards already done by an earlier run with the same spec.
    pub shards_skipped: usize,
    pub episodes_written: usize,
    pub frames_written: u64,
    pub seconds: f64,
    /// True if this run found every shard done and wrote `manifest.json`.
    pub manifest_written: bool,
}

/// `<shard>.json`: written after a shard's arrays are in place; its presence marks it done.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Sidecar {
    format: String,
    shard: ShardEntry,
    index: usize,
    spec: DatasetSpec,
    /// File name → shape.
    files: Vec<(String, Vec<u64>)>,
}

const SIDECAR_FORMAT: &str = "vmsr-dataset-shard";

/// SplitMix64 finaliser: a well-mixed 64-bit function of its input.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seed of shard `k` of a dataset with seed `seed`.
pub fn shard_seed(seed: u64, k: usize) -> u64 {
    mix(mix(seed) ^ k as u64)
}

/// Seed of episode `e` of a shard.
pub fn episode_seed(shard_seed: u64, e: usize) -> u64 {
    mix(shard_seed ^ mix(e as u64 ^ 0x5EED_0000_E915_0DE5))
}

/// A building with the renderer scene precomputed, shared by all workers.
struct LoadedBuilding {
    building: Arc<Building>,
    renderer: Renderer,
}

/// The buildings of a split, each generated on first use and then shared by every worker and
/// every run given the same `SplitBuildings` (generating a floor is the slow part of small
/// runs).
pub struct SplitBuildings {
    split: String,
    names: Vec<String>,
    loaded: Mutex<Vec<Option<Arc<LoadedBuilding>>>>,
}

impl SplitBuildings {
    /// Refuses an unknown split by name; generates nothing yet.
    pub fn new(split: &str) -> Result<SplitBuildings, DatasetError> {
        let names = splits::buildings_in(split)?;
        Ok(SplitBuildings {
            split: split.to_string(),
            loaded: Mutex::new(vec![None; names.len()]),
            names,
        })
    }

    pub fn split(&self) -> &str {
        &self.split
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    fn get(&self, b: usize) -> Result<Arc<LoadedBuilding>, DatasetError> {
        let mut loaded = self.loaded.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(Some(lb)) = loaded.get(b) {
            return Ok(Arc::clone(lb));
        }
        let name = self.names.get(b).ok_or_else(|| DatasetError::Setting {
            key: "building index",
            value: b.to_string(),
            expected: "an index into the split's buildings",
        })?;
        let building = Arc::new(splits::building(name)?);
        let camera = CameraModel {
            height_m: 1.2,
            pitch_deg: 0.0,
            hfov_deg: 60.0,
            width: 8,
            height: 8,
        };
        let renderer = Renderer::new(Arc::clone(&building), camera)?;
        let lb = Arc::new(LoadedBuilding { building, renderer });
        loaded[b] = Some(Arc::clone(&lb));
        Ok(lb)
    }
}

/// Makes this process's shards of `spec` in `dir`, then the manifest if every shard is done.
pub fn generate(
    dir: &Path,
    spec: &DatasetSpec,
    options: &RunOptions,
) -> Result<RunReport, DatasetError> {
    spec.validate()?;
    generate_with(dir, spec, options, &SplitBuildings::new(&spec.split)?)
}

/// As [`generate`], reusing buildings already generated (several datasets of one split, tests).
pub fn generate_with(
    dir: &Path,
    spec: &DatasetSpec,
    options: &RunOptions,
    buildings: &SplitBuildings,
) -> Result<RunReport, DatasetError> {
    spec.validate()?;
    if buildings.split() != spec.split {
        return Err(DatasetError::Setting {
            key: "split",
            value: spec.split.clone(),
            expected: "the split the buildings were loaded for",
        });
    }
    if options.jobs > MAX_JOBS {
        return Err(DatasetError::Setting {
            key: "jobs",
            value: options.jobs.to_string(),
            expected: "expected 0..=256 worker threads (0 = all cores)",
        });
    }
    let started = std::time::Instant::now();
    std::fs::create_dir_all(dir).map_err(|source| DatasetError::CreateDir {
        path: dir.to_owned(),
        source,
    })?;
    let manifest_path = dir.join(MANIFEST);
    if manifest_path.exists() && !options.force {
        return Err(DatasetError::AlreadyComplete {
            dir: dir.to_owned(),
        });
    }
    // Every shard already in the folder, ours or another process's, must be of this dataset:
    // refused before anything is written (with --force, a different one's are removed).
    let mut done = Vec::new();
    for k in sidecars_in(dir)? {
        let sidecar = match read_sidecar(dir, k) {
            Ok(Some(s)) if s.spec == *spec => s,
            Ok(None) => continue,
            Ok(Some(s)) if !options.force => {
                return Err(DatasetError::Mismatch {
                    path: sidecar_path(dir, k),
                    difference: spec_difference(&s.spec, spec, "this run wants"),
                })
            }
            Err(e) if !options.force => return Err(e),
            Ok(Some(s)) => {
                remove_shard(dir, k, Some(&s))?;
                continue;
            }
            Err(_) => {
                remove_shard(dir, k, None)?;
                continue;
            }
        };
        if !options.shards.includes(k) || k >= spec.shard_count() {
            continue;
        }
        if options.force || verify_shard(dir, k, &sidecar, spec).is_err() {
            // Remade: a damaged shard (a truncated array) is not done, whatever its sidecar.
            remove_shard(dir, k, None)?;
        } else {
            done.push(k);
        }
    }
    if manifest_path.exists() {
        std::fs::remove_file(&manifest_path).map_err(|source| DatasetError::Write {
            path: manifest_path.clone(),
            source,
        })?;
    }
    shards::remove_stale_partials(dir)?;
    // Which of our shards still need making.
    done.sort_unstable();
    let todo: Vec<usize> = (0..spec.shard_count())
        .filter(|&k| options.shards.includes(k) && done.binary_search(&k).is_err())
        .collect();
    let skipped = done.len();
    check_free_space(dir, todo.iter().map(|&k| spec.shard_episodes(k)), spec)?;
    check_writable(dir)?;

    let total: usize = todo.iter().map(|&k| spec.shard_episodes(k)).sum();
    let bar = if options.progress {
        indicatif::ProgressBar::new(total as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} episodes, {per_sec}, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("{} {}", spec.kind.name(), spec.split));

    let jobs = if options.jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        options.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| DatasetError::Threads {
            jobs,
            message: e.to_string(),
        })?;
    pool.install(|| {
        todo.par_iter()
            .map(|&k| write_shard(dir, spec, k, buildings, &bar))
            .collect::<Result<Vec<()>, DatasetError>>()
    })?;
    bar.finish_and_clear();

    let manifest_written = match build_manifest(dir) {
        Ok(manifest) => {
            write_manifest(dir, &manifest)?;
            shards::remove_stale_partials(dir)?;
            true
        }
        Err(DatasetError::Incomplete { .. }) => false,
        Err(e) => return Err(e),
    };
    Ok(RunReport {
        shards_written: todo.len(),
        shards_skipped: skipped,
        episodes_written: total,
        frames_written: total as u64 * (spec.steps as u64 + 1),
        seconds: started.elapsed().as_secs_f64(),
        manifest_written,
    })
}

/// Rebuilds `manifest.json` from the shard sidecars (after a multi-machine run whose last
/// process did not see all shards). Fails naming the shards not done.
pub fn index(dir: &Path) -> Result<Manifest, DatasetError> {
    let manifest = build_manifest(dir)?;
    write_manifest(dir, &manifest)?;
    shards::remove_stale_partials(dir)?;
    Ok(manifest)
}

/// Reads and checks a dataset's manifest (every field: see [`Manifest::check`]).
pub fn read_manifest(dir: &Path) -> Result<Manifest, DatasetError> {
    Ok(shards::read_manifest(dir)?)
}

fn camera_for(spec: &DatasetSpec, height_m: f32, pitch_deg: f32) -> CameraModel {
    CameraModel {
        height_m,
        pitch_deg,
        hfov_deg: spec.hfov_deg,
        width: spec.width,
        height: spec.height,
    }
}

/// An episode's renderer: `loaded`'s building through its camera (height, pitch), and, where
/// the spec randomises, in a look and field of view drawn from the episode's seed (a stream of
/// its own, so the episode's other draws are those of a plain dataset).
fn episode_renderer(
    spec: &DatasetSpec,
    loaded: &LoadedBuilding,
    (height_m, pitch_deg): (f32, f32),
    seed: u64,
) -> Result<Renderer, DatasetError> {
    let mut camera = camera_for(spec, height_m, pitch_deg);
    if !spec.randomise {
        return Ok(loaded.renderer.with_camera(camera)?);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ STYLE_SALT);
    let style = Style::sample(&mut rng);
    camera.hfov_deg = (spec.hfov_deg + rng.random_range(-RANDOMISE_HFOV_DEG..=RANDOMISE_HFOV_DEG))
        .clamp(10.0, 170.0);
    Ok(loaded.renderer.with_camera(camera)?.with_style(style))
}

/// One episode in memory, ready to append to the shard's arrays.
struct Episode {
    frames: Vec<u8>,
    poses: Vec<f32>,
    camera: [f32; 2],
    /// interact: actions; walks: expert moves as robot actions.
    actions: Vec<u8>,
    /// interact: collided flags.
    collided: Vec<u8>,
    /// walks: (forward m, turn rad) per move.
    moves: Vec<f32>,
}

impl Episode {
    fn new(spec: &DatasetSpec, camera: [f32; 2]) -> Episode {
        let l = spec.steps;
        Episode {
            frames: Vec::with_capacity((l + 1) * spec.width as usize * spec.height as usize * 3),
            poses: Vec::with_capacity((l + 1) * 3),
            camera,
            actions: Vec::with_capacity(l),
            collided: Vec::with_capacity(l),
            moves: Vec::with_capacity(2 * l),
        }
    }

    fn push_frame(&mut self, renderer: &Renderer, pose: &Pose, frame: &mut RgbImage) {
        renderer.render(pose, frame);
        self.frames.extend_from_slice(frame.as_raw());
        self.poses
            .extend_from_slice(&[pose.x, pose.y, pose.heading]);
    }
}

/// Random interaction from a uniform free start: L actions uniform over left/right/forward
/// executed by the simulated robot (its collision rule), a frame before and after each.
fn interact_episode(
    spec: &DatasetSpec,
    loaded: &LoadedBuilding,
    seed: u64,
) -> Result<Episode, DatasetError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let step_m = INTERACT_STEPS_M[rng.random_range(0..INTERACT_STEPS_M.len())];
    let turn_deg = INTERACT_TURNS_DEG[rng.random_range(0..INTERACT_TURNS_DEG.len())];
    let height_m = rng.random_range(INTERACT_CAMERA_HEIGHT_M.0..=INTERACT_CAMERA_HEIGHT_M.1);
    let pitch_deg = rng.random_range(INTERACT_CAMERA_PITCH_DEG.0..=INTERACT_CAMERA_PITCH_DEG.1);
    let renderer = episode_renderer(spec, loaded, (height_m, pitch_deg), seed)?;
    let robot_config = RobotConfig {
        radius_m: ROBOT_RADIUS_M,
        step_m,
        turn_deg,
        noise: 0.0,
    };
    let start = random_free_pose(&loaded.building, ROBOT_RADIUS_M, &mut rng)?;
    let mut robot = SimRobot::new(
        Arc::clone(&loaded.building),
        &robot_config,
        start,
        rng.random(),
    );
    let mut episode = Episode::new(spec, [height_m, pitch_deg]);
    let mut frame = RgbImage::new(spec.width, spec.height);
    episode.push_frame(&renderer, &robot.current_pose(), &mut frame);
    for _ in 0..spec.steps {
        let action = INTERACT_ACTIONS[rng.random_range(0..INTERACT_ACTIONS.len())];
        let outcome = match robot.execute(action) {
            Ok(outcome) => outcome,
            Err(never) => match never {},
        };
        episode.actions.push(action as u8);
        episode
            .collided
            .push(u8::from(outcome == Outcome::Collided));
        episode.push_frame(&renderer, &robot.current_pose(), &mut frame);
    }
    Ok(episode)
}

/// One expert walk of L moves, each pose rendered through this walk's camera.
fn walk_episode(
    spec: &DatasetSpec,
    loaded: &LoadedBuilding,
    planner: &ExpertPlanner<'_>,
    (shard, index, seed): (usize, usize, u64),
) -> Result<Episode, DatasetError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (height_m, pitch_deg) = sample_video_camera(&mut rng);
    let renderer = episode_renderer(spec, loaded, (height_m, pitch_deg), seed)?;
    let walk = planner
        .walk(spec.steps, &mut rng)
        .map_err(|source| DatasetError::Episode {
            building: loaded.building.name.clone(),
            shard,
            episode: index,
            source,
        })?;
    let mut episode = Episode::new(spec, [height_m, pitch_deg]);
    let mut frame = RgbImage::new(spec.width, spec.height);
    for pose in walk.poses() {
        episode.push_frame(&renderer, &pose, &mut frame);
    }
    for step in &walk.steps {
        episode.actions.push(step.robot_action() as u8);
        episode
            .moves
            .extend_from_slice(&[step.forward_m, step.turn_rad]);
    }
    Ok(episode)
}

/// The arrays of one shard.
struct ShardFiles {
    frames: NpyOut<u8>,
    poses: NpyOut<f32>,
    camera: NpyOut<f32>,
    /// interact: actions; walks: expert.
    actions: NpyOut<u8>,
    collided: Option<NpyOut<u8>>,
    moves: Option<NpyOut<f32>>,
}

impl ShardFiles {
    fn create(dir: &Path, spec: &DatasetSpec, name: &str, n: usize) -> Result<Self, DatasetError> {
        let (n, l) = (n as u64, spec.steps as u64);
        let (h, w) = (spec.height as u64, spec.width as u64);
        let interact = spec.kind == DatasetKind::Interact;
        let action_name = if interact { "actions" } else { "expert" };
        Ok(ShardFiles {
            frames: NpyOut::create_bytes(
                dir,
                format!("{name}-frames.npy"),
                vec![n, l + 1, h, w, 3],
            )?,
            poses: NpyOut::create(dir, format!("{name}-poses.npy"), vec![n, l + 1, 3])?,
            camera: NpyOut::create(dir, format!("{name}-camera.npy"), vec![n, 2])?,
            actions: NpyOut::create(dir, format!("{name}-{action_name}.npy"), vec![n, l])?,
            collided: if interact {
                Some(NpyOut::create(
                    dir,
                    format!("{name}-collided.npy"),
                    vec![n, l],
                )?)
            } else {
                None
            },
            moves: if interact {
                None
            } else {
                Some(NpyOut::create(
                    dir,
                    format!("{name}-moves.npy"),
                    vec![n, l, 2],
                )?)
            },
        })
    }

    fn append(&mut self, e: &Episode) -> Result<(), DatasetError> {
        self.frames.extend_bytes(&e.frames)?;
        self.poses.extend(e.poses.iter().copied())?;
        self.camera.extend(e.camera)?;
        self.actions.extend(e.actions.iter().copied())?;
        if let Some(c) = self.collided.as_mut() {
            c.extend(e.collided.iter().copied())?;
        }
        if let Some(m) = self.moves.as_mut() {
            m.extend(e.moves.iter().copied())?;
        }
        Ok(())
    }

    /// Finishes every file, then renames them all into place; returns name → shape.
    fn commit(mut self, dir: &Path) -> Result<Vec<(String, Vec<u64>)>, DatasetError> {
        self.frames.finish()?;
        self.poses.finish()?;
        self.camera.finish()?;
        self.actions.finish()?;
        if let Some(c) = self.collided.as_mut() {
            c.finish()?;
        }
        if let Some(m) = self.moves.as_mut() {
            m.finish()?;
        }
        let mut files = Vec::new();
        let mut record = |name: &str, shape: &[u64]| files.push((name.to_string(), shape.to_vec()));
        self.frames.commit(dir)?;
        record(self.frames.name(), self.frames.shape());
        self.poses.commit(dir)?;
        record(self.poses.name(), self.poses.shape());
        self.camera.commit(dir)?;
        record(self.camera.name(), self.camera.shape());
        self.actions.commit(dir)?;
        record(self.actions.name(), self.actions.shape());
        if let Some(c) = &self.collided {
            c.commit(dir)?;
            record(c.name(), c.shape());
        }
        if let Some(m) = &self.moves {
            m.commit(dir)?;
            record(m.name(), m.shape());
        }
        Ok(files)
    }
}

fn write_shard(
    dir: &Path,
    spec: &DatasetSpec,
    k: usize,
    buildings: &SplitBuildings,
    bar: &indicatif::ProgressBar,
) -> Result<(), DatasetError> {
    let name = shard_name(k);
    let n = spec.shard_episodes(k);
    let seed = shard_seed(spec.seed, k);
    // The buildings this shard visits (round robin by global episode index).
    let count = buildings.names().len();
    if count == 0 {
        return Err(DatasetError::Setting {
            key: "split",
            value: buildings.split().to_string(),
            expected: "a split with at least one building",
        });
    }
    let mut loaded: Vec<Option<Arc<LoadedBuilding>>> = vec![None; count];
    for e in 0..n {
        let b = (k * spec.per_shard + e) % count;
        if loaded[b].is_none() {
            loaded[b] = Some(buildings.get(b)?);
        }
    }
    let mut files = ShardFiles::create(dir, spec, &name, n)?;
    // Walks: the expert's step and turn are fixed per (shard, building); planners are built
    // lazily, once per building this shard uses.
    let mut planners: HashMap<usize, ExpertPlanner<'_>> = HashMap::new();
    let mut preview: Option<Vec<RgbImage>> = None;
    for e in 0..n {
        let global = k * spec.per_shard + e;
        let b = global % count;
        let lb = loaded[b].as_deref().ok_or_else(|| DatasetError::Setting {
            key: "building index",
            value: b.to_string(),
            expected: "a building loaded for this shard",
        })?;
        let ep_seed = episode_seed(seed, e);
        let episode = match spec.kind {
            DatasetKind::Interact => interact_episode(spec, lb, ep_seed)?,
            DatasetKind::Walks => {
                let planner = match planners.entry(b) {
                    Entry::Occupied(o) => o.into_mut(),
                    Entry::Vacant(v) => {
                        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ mix(0xB11D ^ b as u64)));
                        let mut settings = ExpertSettings::sample_video(ROBOT_RADIUS_M, &mut rng);
                        settings.approach_rate = spec.approach_rate;
                        settings.recovery_rate = spec.recovery_rate;
                        let planner =
                            ExpertPlanner::new(&lb.building, &settings).map_err(|source| {
                                DatasetError::Episode {
                                    building: lb.building.name.clone(),
                                    shard: k,
                                    episode: e,
                                    source,
                                }
                            })?;
                        v.insert(planner)
                    }
                };
                walk_episode(spec, lb, planner, (k, e, ep_seed))?
            }
            DatasetKind::Videos => {
                return Err(DatasetError::Setting {
                    key: "kind",
                    value: "videos".into(),
                    expected: "a kind that is generated (interact, walks)",
                })
            }
        };
        if k == 0 && e == 0 {
            preview = Some(preview_frames(spec, &episode));
        }
        files.append(&episode)?;
        bar.inc(1);
    }
    let written = files.commit(dir)?;
    if let Some(frames) = preview {
        write_preview(dir, &frames)?;
    }
    let sidecar = Sidecar {
        format: SIDECAR_FORMAT.into(),
        shard: ShardEntry {
            name: name.clone(),
            episodes: n,
            seed,
        },
        index: k,
        spec: spec.clone(),
        files: written,
    };
    Ok(write_json_atomically(&sidecar_path(dir, k), &sidecar)?)
}

/// A few evenly spaced frames of an episode.
fn preview_frames(spec: &DatasetSpec, episode: &Episode) -> Vec<RgbImage> {
    let frame_bytes = spec.width as usize * spec.height as usize * 3;
    let count = (spec.steps + 1).min(PREVIEW_FRAMES);
    (0..count)
        .filter_map(|i| {
            let t = if count > 1 {
                i * spec.steps / (count - 1)
            } else {
                0
            };
            let bytes = episode
                .frames
                .get(t * frame_bytes..(t + 1) * frame_bytes)?
                .to_vec();
            RgbImage::from_raw(spec.width, spec.height, bytes)
        })
        .collect()
}

/// Frames side by side with a 2-pixel gap, as `preview.png` (written atomically).
fn write_preview(dir: &Path, frames: &[RgbImage]) -> Result<(), DatasetError> {
    let Some(first) = frames.first() else {
        return Ok(());
    };
    let (w, h) = first.dimensions();
    let gap = 2;
    let n = frames.len() as u32;
    let mut strip = RgbImage::from_pixel(n * w + (n - 1) * gap, h, image::Rgb([255, 255, 255]));
    for (i, f) in frames.iter().enumerate() {
        image::imageops::replace(&mut strip, f, (i as u32 * (w + gap)) as i64, 0);
    }
    let path = dir.join(PREVIEW);
    let temp = dir.join(format!(".{PREVIEW}.{}.partial", std::process::id()));
    let wrap = |source| DatasetError::Write {
        path: path.clone(),
        source,
    };
    strip
        .save_with_format(&temp, image::ImageFormat::Png)
        .map_err(|e| wrap(std::io::Error::other(e.to_string())))?;
    std::fs::rename(&temp, &path).map_err(wrap)
}

fn sidecar_path(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("{}.json", shard_name(k)))
}

/// The shard's sidecar, if there is one.
fn read_sidecar(dir: &Path, k: usize) -> Result<Option<Sidecar>, DatasetError> {
    let path = sidecar_path(dir, k);
    let text = match input::read_text(&path, input::TEXT_LIMIT, "a shard sidecar") {
        Ok(t) => t,
        Err(InputError::Io { cause, .. }) if cause.kind() == std::io::ErrorKind::NotFound => {
            return Ok(None)
        }
        Err(e) => return Err(DatasetError::Input(e)),
    };
    let sidecar: Sidecar = serde_json::from_str(&text).map_err(|e| DatasetError::Parse {
        path: path.clone(),
        message: e.to_string(),
    })?;
    if sidecar.format != SIDECAR_FORMAT || sidecar.index != k {
        return Err(DatasetError::Parse {
            path,
            message: format!(
                "format `{}` shard {}: expected `{SIDECAR_FORMAT}` shard {k}",
                sidecar.format, sidecar.index
            ),
        });
    }
    Ok(Some(sidecar))
}

/// Indices of the shard sidecars (`shard-<digits>.json`) in `dir`, in no particular order.
fn sidecars_in(dir: &Path) -> Result<Vec<usize>, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|source| DatasetError::Read {
        path: dir.to_owned(),
        source,
    })?;
    let mut found = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(digits) = name
            .to_str()
            .and_then(|n| n.strip_prefix("shard-"))
            .and_then(|n| n.strip_suffix(".json"))
        else {
            continue;
        };
        if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
            if let Ok(k) = digits.parse::<usize>() {
                if shard_name(k) == format!("shard-{digits}") {
                    found.push(k);
                }
            }
        }
    }
    Ok(found)
}

/// Forgets shard `k`: its sidecar first (so it no longer counts as done), then the arrays its
/// sidecar lists, when given (a different dataset's shard being replaced under --force).
fn remove_shard(dir: &Path, k: usize, sidecar: Option<&Sidecar>) -> Result<(), DatasetError> {
    let remove = |path: PathBuf| match std::fs::remove_file(&path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(DatasetError::Write { path, source }),
    };
    remove(sidecar_path(dir, k))?;
    let prefix = format!("{}-", shard_name(k));
    for (file, _) in sidecar.map(|s| s.files.as_slice()).unwrap_or_default() {
        // Only this shard's own plain file names; a sidecar naming anything else is not ours.
        if file.starts_with(&prefix) && shards::check_shard_name(file).is_ok() {
            remove(dir.join(file))?;
        }
    }
    Ok(())
}

/// The arrays a shard of `spec` with `n` episodes holds: (file name, shape, dtype), in the
/// order the sidecar records them.
fn shard_layout(spec: &DatasetSpec, k: usize) -> Vec<(String, Vec<u64>, &'static str)> {
    let name = shard_name(k);
    let (n, l) = (spec.shard_episodes(k) as u64, spec.steps as u64);
    let (h, w) = (spec.height as u64, spec.width as u64);
    let file = |suffix: &str| format!("{name}-{suffix}.npy");
    let mut files = vec![
        (file("frames"), vec![n, l + 1, h, w, 3], "|u1"),
        (file("poses"), vec![n, l + 1, 3], "<f4"),
        (file("camera"), vec![n, 2], "<f4"),
    ];
    match spec.kind {
        DatasetKind::Interact => {
            files.push((file("actions"), vec![n, l], "|u1"));
            files.push((file("collided"), vec![n, l], "|u1"));
        }
        DatasetKind::Walks => {
            files.push((file("expert"), vec![n, l], "|u1"));
            files.push((file("moves"), vec![n, l, 2], "<f4"));
        }
        DatasetKind::Videos => {}
    }
    files
}

/// Checks a done shard against `spec`: its sidecar's entry, the files it records and each
/// array's header (dtype, order, shape) and size on disk. A shard truncated by a full disk or
/// a copy cut short fails here, so it is neither listed in a manifest nor skipped on resume.
fn verify_shard(
    dir: &Path,
    k: usize,
    sidecar: &Sidecar,
    spec: &DatasetSpec,
) -> Result<(), DatasetError> {
    let damaged = |path: PathBuf, problem: String| DatasetError::Damaged {
        problem: format!("{}: {problem}", path.display()),
        path,
    };
    let expected_entry = ShardEntry {
        name: shard_name(k),
        episodes: spec.shard_episodes(k),
        seed: shard_seed(spec.seed, k),
    };
    if sidecar.shard != expected_entry {
        return Err(damaged(
            sidecar_path(dir, k),
            format!(
                "records shard {}, expected shard {}",
                entry_text(&sidecar.shard),
                entry_text(&expected_entry)
            ),
        ));
    }
    let layout = shard_layout(spec, k);
    let recorded: Vec<_> = layout
        .iter()
        .map(|(f, s, _)| (f.clone(), s.clone()))
        .collect();
    if sidecar.files != recorded {
        return Err(damaged(
            sidecar_path(dir, k),
            files_mismatch(&sidecar.files, &recorded),
        ));
    }
    for (file, shape, descr) in &layout {
        let path = dir.join(file);
        let npy = NpyFile::open(&path).map_err(|e| DatasetError::Damaged {
            path: path.clone(),
            problem: e.to_string(),
        })?;
        let h = &npy.header;
        let found: Vec<u64> = h.shape.iter().map(|&d| d as u64).collect();
        if h.descr != *descr || h.fortran_order || found != *shape {
            return Err(damaged(
                path,
                format!(
                    "holds dtype `{}` shape {}{}, the shard records `{descr}` shape {}",
                    h.descr,
                    shape_text(&found),
                    if h.fortran_order {
                        " in Fortran order"
                    } else {
                        ""
                    },
                    shape_text(shape),
                ),
            ));
        }
    }
    Ok(())
}

/// A sidecar's shard entry in words: name, episodes and seed.
fn entry_text(e: &ShardEntry) -> String {
    format!(
        "`{}` ({} episode{}, seed {})",
        e.name.escape_debug(),
        e.episodes,
        if e.episodes == 1 { "" } else { "s" },
        e.seed
    )
}

/// How a sidecar's file list differs from the shard's layout, in words: the first file that
/// differs, or the count.
fn files_mismatch(found: &[(String, Vec<u64>)], expected: &[(String, Vec<u64>)]) -> String {
    let file = |(name, shape): &(String, Vec<u64>)| {
        format!("file `{}` shape {}", name.escape_debug(), shape_text(shape))
    };
    match found.iter().zip(expected).position(|(f, e)| f != e) {
        Some(k) => format!(
            "its `files` list has {} as file {}, expected {}",
            file(&found[k]),
            k + 1,
            file(&expected[k])
        ),
        None if found.len() > expected.len() => format!(
            "its `files` list has {} files, expected {}: {} is not part of a shard",
            found.len(),
            expected.len(),
            file(&found[expected.len()])
        ),
        None => format!(
            "its `files` list has {} files, expected {}: {} is missing",
            found.len(),
            expected.len(),
            file(&expected[found.len()])
        ),
    }
}

/// Names the first field in which two specs differ: `found` is the folder's, `wanted` is
/// described by `wanted_by` ("this run wants").
fn spec_difference(found: &DatasetSpec, wanted: &DatasetSpec, wanted_by: &str) -> String {
    let (a, b) = (
        serde_json::to_value(found).unwrap_or_default(),
        serde_json::to_value(wanted).unwrap_or_default(),
    );
    if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
        for (key, va) in a {
            if b.get(key) != Some(va) {
                let vb = b.get(key).cloned().unwrap_or_default();
                return format!("{key}: found {va}, {wanted_by} {vb}");
            }
        }
    }
    "settings differ".into()
}

/// The manifest, if shard 0's spec is shared by every shard's sidecar and every shard's
/// arrays match what its sidecar records (headers and sizes on disk).
fn build_manifest(dir: &Path) -> Result<Manifest, DatasetError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(DatasetError::Folder {
                dir: dir.to_owned(),
                what: "is not a folder",
            })
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DatasetError::Folder {
                dir: dir.to_owned(),
                what: "no such folder",
            })
        }
        Err(source) => {
            return Err(DatasetError::Read {
                path: dir.to_owned(),
                source,
            })
        }
    }
    let Some(first) = read_sidecar(dir, 0)? else {
        if sidecars_in(dir)?.is_empty() {
            return Err(DatasetError::NoShards {
                dir: dir.to_owned(),
            });
        }
        return Err(DatasetError::Incomplete {
            dir: dir.to_owned(),
            missing: shard_name(0),
        });
    };
    let spec = first.spec.clone();
    // The spec is read from a file: checked before it sizes anything.
    spec.validate().map_err(|e| DatasetError::Parse {
        path: sidecar_path(dir, 0),
        message: e.to_string(),
    })?;
    let mut shards = Vec::with_capacity(spec.shard_count());
    let mut missing = Vec::new();
    for k in 0..spec.shard_count() {
        match read_sidecar(dir, k)? {
            Some(s) if s.spec == spec => {
                verify_shard(dir, k, &s, &spec)?;
                shards.push(s.shard);
            }
            Some(s) => {
                return Err(DatasetError::Mismatch {
                    path: sidecar_path(dir, k),
                    difference: spec_difference(&s.spec, &spec, "shard-00000.json says"),
                })
            }
            None => missing.push(shard_name(k)),
        }
    }
    if !missing.is_empty() {
        let shown: Vec<_> = missing.iter().take(8).cloned().collect();
        let more = missing.len().saturating_sub(shown.len());
        let mut text = shown.join(", ");
        if more > 0 {
            text.push_str(&format!(" and {more} more"));
        }
        return Err(DatasetError::Incomplete {
            dir: dir.to_owned(),
            missing: text,
        });
    }
    Ok(Manifest {
        format: "vmsr-dataset".into(),
        version: 1,
        kind: spec.kind,
        split: spec.split.clone(),
        buildings: splits::buildings_in(&spec.split)?,
        seed: spec.seed,
        image: ImageSize {
            height: spec.height,
            width: spec.width,
        },
        steps: spec.steps,
        episodes: spec.episodes,
        shards,
        settings: spec.settings(),
        software: format!("vmsr {}", env!("CARGO_PKG_VERSION")),
    })
}

fn write_manifest(dir: &Path, manifest: &Manifest) -> Result<(), DatasetError> {
    Ok(write_json_atomically(&dir.join(MANIFEST), manifest)?)
}

/// Fails early, before anything is written, if the folder cannot take a file.
fn check_writable(dir: &Path) -> Result<(), DatasetError> {
    let probe = dir.join(format!(".write-test.{}.partial", std::process::id()));
    let result = File::create(&probe).and_then(|mut f| f.write_all(b"ok"));
    let _ = std::fs::remove_file(&probe);
    result.map_err(|source| DatasetError::Write {
        path: dir.to_owned(),
        source,
    })
}

/// Refuses to start when the shards clearly will not fit (with 5 % to spare). The free space
/// comes from statvfs(3); where the system cannot say, the check is skipped and a full disk
/// is still reported by the write that fails (and the half shard is removed).
fn check_free_space(
    dir: &Path,
    episodes: impl Iterator<Item = usize>,
    spec: &DatasetSpec,
) -> Result<(), DatasetError> {
    let needed = episodes.map(|n| n as u64).sum::<u64>() * spec.episode_bytes();
    let needed = needed + needed / 20;
    if let Some(free) = free_bytes(dir) {
        if needed > free {
            return Err(DatasetError::NoSpace {
                dir: dir.to_owned(),
                needed_mb: needed.div_ceil(1 << 20),
                free_mb: free >> 20,
            });
        }
    }
    Ok(())
}

/// Bytes available to this user on the file system holding `dir` (statvfs(3): blocks
/// available to unprivileged users times the fragment size), if the system says.
fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    let mut st = std::mem::MaybeUninit::<libc::statvfs>::uninit();
    // SAFETY: a NUL-terminated path and a buffer of the struct's size; read only on success.
    let st = unsafe {
        if libc::statvfs(path.as_ptr(), st.as_mut_ptr()) != 0 {
            return None;
        }
        st.assume_init()
    };
    #[allow(clippy::unnecessary_cast)] // the field types differ between platforms
    Some((st.f_bavail as u64).saturating_mul(st.f_frsize as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_space_is_what_the_file_system_says() {
        let free = free_bytes(&std::env::temp_dir()).expect("statvfs of the temporary folder");
        assert!(free > 0);
        assert_eq!(free_bytes(Path::new("/no/such/folder/vmsr")), None);
    }

    #[test]
    fn shard_selection_parses_and_refuses_nonsense() {
        let s: ShardSelection = "1/3".parse().unwrap();
        assert_eq!(s, ShardSelection { index: 1, count: 3 });
        assert!(s.includes(4) && !s.includes(3));
        assert!("3/3".parse::<ShardSelection>().is_err());
        assert!("1".parse::<ShardSelection>().is_err());
        assert!("a/2".parse::<ShardSelection>().unwrap_err().contains("`a`"));
    }

    #[test]
    fn shards_cover_the_episodes() {
        let spec = DatasetSpec {
            kind: DatasetKind::Interact,
            split: "train-inverse".into(),
            seed: 0,
            episodes: 250,
            steps: 30,
            width: 80,
            height: 60,
            hfov_deg: 60.0,
            per_shard: 100,
            approach_rate: 0.0,
            recovery_rate: 0.0,
            randomise: false,
        };
        assert_eq!(spec.shard_count(), 3);
        let sizes: Vec<_> = (0..3).map(|k| spec.shard_episodes(k)).collect();
        assert_eq!(sizes, vec![100, 100, 50]);
    }

    #[test]
    fn seeds_differ_by_shard_and_episode() {
        let a = shard_seed(1, 0);
        assert_ne!(a, shard_seed(1, 1));
        assert_ne!(a, shard_seed(2, 0));
        assert_ne!(episode_seed(a, 0), episode_seed(a, 1));
        assert_eq!(episode_seed(a, 5), episode_seed(shard_seed(1, 0), 5));
    }
}
