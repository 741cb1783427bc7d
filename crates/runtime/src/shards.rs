//! The dataset folder format, shared by everything that writes or reads one: the laboratory's
//! generators (`vmsr dataset`), `vmsr label` and the robot's own recorder (`vmsr record
//! interact`). A dataset is `manifest.json` (written last, atomically: a folder with a
//! manifest holds a whole dataset) and `.npy` shards, which numpy reads memory-mapped:
//!
//! ```text
//! <shard>-frames.npy   u8  [n, L+1, H, W, 3]
//! <shard>-poses.npy    f32 [n, L+1, 3]     (x, y metres, heading radians)
//! <shard>-camera.npy   f32 [n, 2]          (height metres, pitch degrees)
//! interact: <shard>-actions.npy u8 [n, L], <shard>-collided.npy u8 [n, L]
//! walks:    <shard>-expert.npy  u8 [n, L], <shard>-moves.npy f32 [n, L, 2]
//! videos:   frames and <shard>-origin.npy u32 [n, 2] only
//! ```
//!
//! Arrays are written under hidden temporary names, synced and renamed into place
//! ([`NpyOut`]), so a crash never leaves half an array under a shard's name.

use crate::input::{self, InputError};
use npyz::WriterBuilder;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Most episodes a dataset may have (the paper's video dataset has 217K clips).
pub const MAX_EPISODES: usize = 10_000_000;
/// Most shards a dataset may have (each is a handful of files and a sidecar).
pub const MAX_SHARDS: usize = 100_000;
/// Largest image side a manifest may declare, pixels.
pub const MAX_IMAGE_SIDE: u32 = 4096;
/// Most actions per episode.
pub const MAX_STEPS: usize = 100_000;
/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";

/// Why a dataset file could not be written or read; each names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FormatError {
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A bounded read refused (FIFO, device, oversized); its message names the file and cause.
    #[error("{0}")]
    Input(InputError),
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
}

/// Which kind of dataset a folder holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetKind {
    /// Random interaction: frames, the random actions, collisions.
    Interact,
    /// Expert walks: frames only, with the expert's true moves kept apart for judging labels.
    Walks,
    /// Frames picked from video files by `vmsr label FOLDER` ([`VideoDataset`]): frames and
    /// where each episode came from, nothing known about the moves.
    Videos,
}

impl DatasetKind {
    pub fn name(self) -> &'static str {
        match self {
            DatasetKind::Interact => "interact",
            DatasetKind::Walks => "walks",
            DatasetKind::Videos => "videos",
        }
    }
}

/// One entry of the manifest's shard list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardEntry {
    pub name: String,
    pub episodes: usize,
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageSize {
    pub height: u32,
    pub width: u32,
}

/// `manifest.json`, exactly as the Python tools read it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    pub kind: DatasetKind,
    pub split: String,
    pub buildings: Vec<String>,
    pub seed: u64,
    pub image: ImageSize,
    pub steps: usize,
    pub episodes: usize,
    pub shards: Vec<ShardEntry>,
    pub settings: serde_json::Value,
    pub software: String,
}

/// Name of shard `k`.
pub fn shard_name(k: usize) -> String {
    format!("shard-{k:05}")
}

/// Reads and checks a dataset's manifest (every field: see [`Manifest::check`]).
pub fn read_manifest(dir: &Path) -> Result<Manifest, FormatError> {
    let path = dir.join(MANIFEST);
    let text = input::read_text(&path, input::TEXT_LIMIT, "a dataset manifest")
        .map_err(FormatError::Input)?;
    let manifest: Manifest = serde_json::from_str(&text).map_err(|e| FormatError::Parse {
        path: path.clone(),
        message: format!("not a vmsr dataset manifest: {e}"),
    })?;
    manifest
        .check()
        .map_err(|message| FormatError::Parse { path, message })?;
    Ok(manifest)
}

impl Manifest {
    /// Refuses a manifest that cannot describe a readable dataset: the format and version, an
    /// image size of 1..=4096 pixels a side, 1..=100000 steps, shard names that are plain file
    /// names (no path separators, no `..`, no leading dot), each used once, each shard with at
    /// least one episode, and episode counts that add up. The message names the key.
    pub fn check(&self) -> Result<(), String> {
        if self.format != "vmsr-dataset" || self.version != 1 {
            return Err(format!(
                "format `{}` version {}: expected `vmsr-dataset` version 1",
                self.format, self.version
            ));
        }
        for (key, v) in [
            ("image.height", self.image.height),
            ("image.width", self.image.width),
        ] {
            if !(1..=MAX_IMAGE_SIDE).contains(&v) {
                return Err(format!("`{key}` = {v}: expected 1..=4096 pixels"));
            }
        }
        if !(1..=MAX_STEPS).contains(&self.steps) {
            return Err(format!(
                "`steps` = {}: expected 1..=100000 actions per episode",
                self.steps
            ));
        }
        if self.shards.is_empty() {
            return Err("`shards` is empty".into());
        }
        if self.shards.len() > MAX_SHARDS {
            return Err(format!(
                "`shards` lists {} shards: at most 100000",
                self.shards.len()
            ));
        }
        let mut names = std::collections::HashSet::new();
        let mut listed = 0usize;
        for (i, shard) in self.shards.iter().enumerate() {
            check_shard_name(&shard.name)
                .map_err(|why| format!("`shards[{i}].name` = {:?}: {why}", shard.name))?;
            if !names.insert(shard.name.as_str()) {
                return Err(format!(
                    "`shards[{i}].name` = {:?} is listed twice",
                    shard.name
                ));
            }
            if !(1..=MAX_EPISODES).contains(&shard.episodes) {
                return Err(format!(
                    "`shards[{i}].episodes` = {}: expected 1..=10000000",
                    shard.episodes
                ));
            }
            listed += shard.episodes;
        }
        if listed != self.episodes {
            return Err(format!(
                "shards hold {listed} episodes, `episodes` says {}",
                self.episodes
            ));
        }
        Ok(())
    }

    /// Shape of a shard's `frames` array: [episodes, steps + 1, height, width, 3].
    pub fn frames_shape(&self, shard: &ShardEntry) -> [usize; 5] {
        [
            shard.episodes,
            self.steps + 1,
            self.image.height as usize,
            self.image.width as usize,
            3,
        ]
    }
}

/// A shard name is used as a file name prefix inside the dataset folder: refuse anything that
/// could name a file elsewhere (separators, `..`, absolute paths) or a hidden one.
pub fn check_shard_name(name: &str) -> Result<(), &'static str> {
    if name.is_empty() || name.len() > 200 {
        return Err("expected 1..=200 characters");
    }
    if name.starts_with('.') || name.contains("..") {
        return Err("a shard name may not start with `.` or contain `..`");
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
    {
        return Err("expected letters, digits, `-`, `_` and `.` only (no path separators)");
    }
    Ok(())
}

/// One `.npy` array being written under a temporary name.
pub struct NpyOut<T: npyz::AutoSerialize> {
    name: String,
    temp: PathBuf,
    shape: Vec<u64>,
    writer: Option<npyz::NpyWriter<T, BufWriter<File>>>,
    /// A byte array written in whole slices after npyz's header, and the bytes still due.
    raw: Option<(BufWriter<File>, u64)>,
}

impl<T: npyz::AutoSerialize> NpyOut<T> {
    /// The file name it will have in its folder.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The array's shape.
    pub fn shape(&self) -> &[u64] {
        &self.shape
    }

    /// An array of `shape` that will be `dir/name`, written under a temporary name until
    /// [`NpyOut::commit`].
    pub fn create(dir: &Path, name: String, shape: Vec<u64>) -> Result<NpyOut<T>, FormatError> {
        let temp = dir.join(format!(".{name}.{}.partial", std::process::id()));
        let wrap = |source| FormatError::Write {
            path: temp.clone(),
            source,
        };
        let file = File::create(&temp).map_err(wrap)?;
        let writer = npyz::WriteOptions::<T>::new()
            .default_dtype()
            .shape(&shape)
            .writer(BufWriter::with_capacity(1 << 20, file))
            .begin_nd()
            .map_err(wrap)?;
        Ok(NpyOut {
            name,
            temp,
            shape,
            writer: Some(writer),
            raw: None,
        })
    }

    pub fn extend(&mut self, values: impl IntoIterator<Item = T>) -> Result<(), FormatError> {
        match self.writer.as_mut() {
            Some(w) => w.extend(values).map_err(|source| FormatError::Write {
                path: self.temp.clone(),
                source,
            }),
            None => Ok(()),
        }
    }

    /// Finishes the file and syncs it to disk (still under its temporary name).
    pub fn finish(&mut self) -> Result<(), FormatError> {
        let wrap = |source| FormatError::Write {
            path: self.temp.clone(),
            source,
        };
        if let Some(w) = self.writer.take() {
            w.finish().map_err(wrap)?;
        }
        if let Some((file, due)) = self.raw.take() {
            if due != 0 {
                return Err(wrap(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!(
                        "{due} byte(s) short of the shape {}",
                        shape_text(&self.shape)
                    ),
                )));
            }
            file.into_inner().map_err(|e| wrap(e.into_error()))?;
        }
        File::open(&self.temp)
            .and_then(|f| f.sync_all())
            .map_err(wrap)
    }

    pub fn commit(&self, dir: &Path) -> Result<(), FormatError> {
        let target = dir.join(&self.name);
        std::fs::rename(&self.temp, &target).map_err(|source| FormatError::Write {
            path: target,
            source,
        })
    }
}

impl NpyOut<u8> {
    /// A byte array (frames) written slice by slice: npyz writes one element per call, which
    /// cost a quarter of a walk's time. The header is npyz's own, so the file is the same.
    pub fn create_bytes(
        dir: &Path,
        name: String,
        shape: Vec<u64>,
    ) -> Result<NpyOut<u8>, FormatError> {
        let temp = dir.join(format!(".{name}.{}.partial", std::process::id()));
        let wrap = |source| FormatError::Write {
            path: temp.clone(),
            source,
        };
        let mut header = Vec::new();
        // npyz writes the header as it begins; dropped before any element it writes nothing
        // more (its check that the shape was filled fails, and drop ignores that).
        drop(
            npyz::WriteOptions::<u8>::new()
                .default_dtype()
                .shape(&shape)
                .writer(&mut header)
                .begin_nd()
                .map_err(wrap)?,
        );
        let mut file = BufWriter::with_capacity(1 << 20, File::create(&temp).map_err(wrap)?);
        file.write_all(&header).map_err(wrap)?;
        let due = shape.iter().product();
        Ok(NpyOut {
            name,
            temp,
            shape,
            writer: None,
            raw: Some((file, due)),
        })
    }

    pub fn extend_bytes(&mut self, bytes: &[u8]) -> Result<(), FormatError> {
        let wrap = |source| FormatError::Write {
            path: self.temp.clone(),
            source,
        };
        if let Some((file, due)) = self.raw.as_mut() {
            *due = due.checked_sub(bytes.len() as u64).ok_or_else(|| {
                wrap(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!(
                        "more bytes than the shape {} holds",
                        shape_text(&self.shape)
                    ),
                ))
            })?;
            file.write_all(bytes).map_err(wrap)?;
        }
        Ok(())
    }
}

impl<T: npyz::AutoSerialize> Drop for NpyOut<T> {
    /// A file never committed is removed, so a failed shard leaves nothing behind.
    fn drop(&mut self) {
        self.writer.take();
        self.raw.take();
        let _ = std::fs::remove_file(&self.temp);
    }
}

/// Writes JSON to a temporary name, syncs it and renames it over `path`.
pub fn write_json_atomically<T: Serialize>(path: &Path, value: &T) -> Result<(), FormatError> {
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temp = path.with_file_name(format!(".{file_name}.{}.partial", std::process::id()));
    let wrap = |source| FormatError::Write {
        path: path.to_owned(),
        source,
    };
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| wrap(std::io::Error::other(e.to_string())))?;
    let result = File::create(&temp)
        .and_then(|mut f| {
            f.write_all(text.as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()
        })
        .and_then(|()| std::fs::rename(&temp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result.map_err(wrap)
}

/// A shape in words: `1x3x60x80x3` (`scalar` for none).
pub fn shape_text(shape: &[u64]) -> String {
    if shape.is_empty() {
        return "scalar".into();
    }
    shape
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join("x")
}

/// A temporary file left by a process that is still running but has not written for this
/// long is stale (a writer appends every few seconds).
const STALE_PARTIAL: std::time::Duration = std::time::Duration::from_secs(600);

/// Removes the temporaries ([`NpyOut`], [`write_json_atomically`]: `.NAME.PID.partial`) in
/// `dir` of writers that are gone: a process killed mid-shard leaves them, and nothing else
/// would. One is stale when the process that named it is not running on this machine, or
/// when it has not been written to for [`STALE_PARTIAL`] (a writer on another machine sharing
/// the folder appends every few seconds); this process's own are kept.
pub fn remove_stale_partials(dir: &Path) -> Result<(), FormatError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    let own = std::process::id();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(stem) = name
            .strip_prefix('.')
            .and_then(|n| n.strip_suffix(".partial"))
        else {
            continue;
        };
        let pid = stem
            .rsplit_once('.')
            .and_then(|(_, p)| p.parse::<u32>().ok());
        if pid == Some(own) {
            continue;
        }
        let old = entry
            .metadata()
            .ok()
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > STALE_PARTIAL);
        let gone = pid.is_some_and(|p| !process_running(p));
        if old || gone {
            let path = entry.path();
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(FormatError::Write { path, source }),
            }
        }
    }
    Ok(())
}

/// Whether a process with this id runs on this machine (signal 0 checks without sending):
/// whether a temporary file named by it may still be being written.
pub fn process_running(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if pid <= 0 {
        return false;
    }
    // SAFETY: kill with signal 0 sends nothing; it only reports whether the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_array_appears_whole_on_commit_and_nothing_is_left_when_dropped() {
        let dir = std::env::temp_dir().join(format!("vmsr-shards-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut a = NpyOut::<f32>::create(&dir, "a.npy".into(), vec![2, 3]).unwrap();
        a.extend((0..6).map(|v| v as f32)).unwrap();
        a.finish().unwrap();
        assert!(!dir.join("a.npy").exists(), "not before commit");
        a.commit(&dir).unwrap();
        let read = npyz::NpyFile::new(File::open(dir.join("a.npy")).unwrap()).unwrap();
        assert_eq!(read.shape(), [2, 3]);
        assert_eq!(
            read.into_vec::<f32>().unwrap(),
            [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        );
        // Short of its shape: finish refuses, and dropping it removes the temporary.
        let mut b = NpyOut::create_bytes(&dir, "b.npy".into(), vec![4]).unwrap();
        b.extend_bytes(&[1, 2]).unwrap();
        assert!(
            b.extend_bytes(&[0; 3]).is_err(),
            "more than the shape holds"
        );
        assert!(b.finish().is_err());
        drop(b);
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(names, ["a.npy"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn shard_names_cannot_reach_outside_the_folder() {
        for bad in ["../x", ".hidden", "a/b", "", "a b"] {
            assert!(check_shard_name(bad).is_err(), "{bad:?}");
        }
        assert!(check_shard_name(&shard_name(7)).is_ok());
    }
}
