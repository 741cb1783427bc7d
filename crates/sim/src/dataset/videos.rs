//! A dataset of frames picked from video files (kind `videos`), so that training reads exactly
//! the frames `vmsr label FOLDER` labelled. Each video is cut into consecutive episodes of L
//! moves (L + 1 frames, the last frame of one episode the first of the next); the moves left
//! at a video's end are dropped. One shard per video that holds an episode:
//!
//! ```text
//! <shard>-frames.npy  u8  [n, L+1, H, W, 3]
//! <shard>-origin.npy  u32 [n, 2]   (video index into the manifest's `buildings`, first frame)
//! ```
//!
//! The folder is written whole or not at all: under a hidden temporary name beside it, renamed
//! into place by [`VideoDataset::finish`] once every shard and the manifest are complete.

use super::{
    shard_name, write_manifest, DatasetError, DatasetKind, ImageSize, Manifest, NpyOut, ShardEntry,
    MANIFEST, MAX_STEPS,
};
use std::path::{Path, PathBuf};

/// A videos dataset being written.
pub struct VideoDataset {
    temp: PathBuf,
    dest: PathBuf,
    image: ImageSize,
    steps: usize,
    videos: Vec<String>,
    shards: Vec<ShardEntry>,
    committed: bool,
}

impl VideoDataset {
    /// Starts a dataset that will be `dest`: frames of `width` x `height`, episodes of `steps`
    /// moves. `dest` must not exist, or be a videos dataset (which [`VideoDataset::finish`]
    /// replaces); anything else there is refused now, before any video is decoded.
    pub fn create(
        dest: &Path,
        width: u32,
        height: u32,
        steps: usize,
    ) -> Result<VideoDataset, DatasetError> {
        let setting = |key, value: String, expected| DatasetError::Setting {
            key,
            value,
            expected,
        };
        if !(1..=MAX_STEPS).contains(&steps) {
            return Err(setting(
                "steps",
                steps.to_string(),
                "expected 1..=100000 moves per episode",
            ));
        }
        if std::fs::symlink_metadata(dest).is_ok() && !is_videos_dataset(dest) {
            return Err(setting(
                "frames folder",
                dest.display().to_string(),
                "expected a new folder, or a videos dataset an earlier `vmsr label` wrote there",
            ));
        }
        let name = dest
            .file_name()
            .ok_or_else(|| setting("frames folder", dest.display().to_string(), "a folder name"))?
            .to_string_lossy()
            .into_owned();
        let temp = dest.with_file_name(format!(".{name}.{}.partial", std::process::id()));
        let _ = std::fs::remove_dir_all(&temp);
        std::fs::create_dir_all(&temp).map_err(|source| DatasetError::CreateDir {
            path: temp.clone(),
            source,
        })?;
        Ok(VideoDataset {
            temp,
            dest: dest.to_owned(),
            image: ImageSize { height, width },
            steps,
            videos: Vec::new(),
            shards: Vec::new(),
            committed: false,
        })
    }

    /// Moves per episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The episodes a video of `frames` picked frames gives.
    pub fn episodes_in(&self, frames: usize) -> usize {
        frames.saturating_sub(1) / self.steps
    }

    /// Adds one video's picked frames (`count` frames, row-major RGB at the dataset's size) as
    /// its episodes; returns how many (0: too short for one, and nothing is written).
    pub fn add_video(
        &mut self,
        name: &str,
        data: &[u8],
        count: usize,
    ) -> Result<usize, DatasetError> {
        let frame = 3 * self.image.width as usize * self.image.height as usize;
        if data.len() != frame * count {
            return Err(DatasetError::Setting {
                key: "frames",
                value: format!("{} bytes for {count} frames", data.len()),
                expected: "width x height x 3 bytes a frame",
            });
        }
        let index = self.videos.len();
        self.videos.push(name.to_owned());
        let n = self.episodes_in(count);
        if n == 0 {
            return Ok(0);
        }
        let shard = shard_name(self.shards.len());
        let (l, h, w) = (
            self.steps as u64,
            u64::from(self.image.height),
            u64::from(self.image.width),
        );
        let mut frames = NpyOut::create_bytes(
            &self.temp,
            format!("{shard}-frames.npy"),
            vec![n as u64, l + 1, h, w, 3],
        )?;
        let mut origin =
            NpyOut::<u32>::create(&self.temp, format!("{shard}-origin.npy"), vec![n as u64, 2])?;
        for e in 0..n {
            let first = e * self.steps;
            frames.extend_bytes(&data[first * frame..(first + self.steps + 1) * frame])?;
            origin.extend([index as u32, first as u32])?;
        }
        frames.finish()?;
        origin.finish()?;
        frames.commit(&self.temp)?;
        origin.commit(&self.temp)?;
        self.shards.push(ShardEntry {
            name: shard,
            episodes: n,
            seed: 0,
        });
        Ok(n)
    }

    /// Episodes so far.
    pub fn episodes(&self) -> usize {
        self.shards.iter().map(|s| s.episodes).sum()
    }

    /// Writes the manifest and moves the folder into place (replacing an earlier videos
    /// dataset there). `settings` says how the frames were picked.
    pub fn finish(mut self, settings: serde_json::Value) -> Result<Manifest, DatasetError> {
        if self.shards.is_empty() {
            return Err(DatasetError::Setting {
                key: "videos",
                value: format!("{} video(s)", self.videos.len()),
                expected: "at least one video long enough for an episode of --steps moves",
            });
        }
        let manifest = Manifest {
            format: "vmsr-dataset".into(),
            version: 1,
            kind: DatasetKind::Videos,
            split: "videos".into(),
            buildings: std::mem::take(&mut self.videos),
            seed: 0,
            image: self.image.clone(),
            steps: self.steps,
            episodes: self.episodes(),
            shards: std::mem::take(&mut self.shards),
            settings,
            software: format!("vmsr {}", env!("CARGO_PKG_VERSION")),
        };
        manifest.check().map_err(|message| DatasetError::Parse {
            path: self.dest.join(MANIFEST),
            message,
        })?;
        write_manifest(&self.temp, &manifest)?;
        let wrap = |source| DatasetError::Write {
            path: self.dest.clone(),
            source,
        };
        if std::fs::symlink_metadata(&self.dest).is_ok() {
            if !is_videos_dataset(&self.dest) {
                return Err(DatasetError::Setting {
                    key: "frames folder",
                    value: self.dest.display().to_string(),
                    expected: "a videos dataset to replace (something else appeared there)",
                });
            }
            std::fs::remove_dir_all(&self.dest).map_err(wrap)?;
        }
        std::fs::rename(&self.temp, &self.dest).map_err(wrap)?;
        self.committed = true;
        Ok(manifest)
    }
}

impl Drop for VideoDataset {
    /// Unfinished: the temporary folder goes, and nothing at `dest` changed.
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.temp);
        }
    }
}

/// A folder holding a videos dataset's manifest (what `finish` may replace).
fn is_videos_dataset(dir: &Path) -> bool {
    std::fs::symlink_metadata(dir).is_ok_and(|m| m.is_dir())
        && super::read_manifest(dir).is_ok_and(|m| m.kind == DatasetKind::Videos)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vmsr-videos-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn videos_are_cut_into_episodes_and_the_folder_appears_whole() {
        let dir = scratch("cut");
        let dest = dir.join("frames");
        let mut ds = VideoDataset::create(&dest, 4, 2, 3).unwrap();
        let frame = 4 * 2 * 3;
        // 8 frames: episodes [0..=3], [3..=6]; frame 7 left over.
        let a: Vec<u8> = (0..8)
            .flat_map(|k| std::iter::repeat_n(k as u8, frame))
            .collect();
        assert_eq!(ds.add_video("a.mp4", &a, 8).unwrap(), 2);
        // Too short: no shard, but it keeps its index.
        assert_eq!(ds.add_video("b.mp4", &a[..3 * frame], 3).unwrap(), 0);
        assert_eq!(ds.add_video("c.mp4", &a[..4 * frame], 4).unwrap(), 1);
        assert!(!dest.exists(), "nothing in place before finish");
        let m = ds.finish(serde_json::json!({"pick": "test"})).unwrap();
        assert_eq!(
            (m.kind, m.episodes, m.steps, m.shards.len()),
            (DatasetKind::Videos, 3, 3, 2)
        );
        assert_eq!(m.buildings, ["a.mp4", "b.mp4", "c.mp4"]);
        let read = crate::dataset::read_manifest(&dest).unwrap();
        assert_eq!(read, m);
        let frames = crate::npy::NpyFile::open(&dest.join("shard-00000-frames.npy")).unwrap();
        assert_eq!(frames.header.shape, vec![2, 4, 2, 4, 3]);
        let bytes = std::fs::read(dest.join("shard-00000-frames.npy")).unwrap();
        let body = &bytes[bytes.len() - 2 * 4 * frame..];
        let firsts: Vec<u8> = (0..8).map(|f| body[f * frame]).collect();
        assert_eq!(firsts, [0, 1, 2, 3, 3, 4, 5, 6]);
        let origin = std::fs::read(dest.join("shard-00001-origin.npy")).unwrap();
        let tail: Vec<u8> = origin[origin.len() - 8..].to_vec();
        assert_eq!(tail, [2, 0, 0, 0, 0, 0, 0, 0], "video 2, first frame 0");
        // A second run replaces it; a folder that is not a videos dataset is refused.
        let mut again = VideoDataset::create(&dest, 4, 2, 3).unwrap();
        again.add_video("a.mp4", &a, 8).unwrap();
        assert_eq!(again.finish(serde_json::json!({})).unwrap().episodes, 2);
        let other = dir.join("other");
        std::fs::create_dir_all(&other).unwrap();
        std::fs::write(other.join("notes.txt"), "mine").unwrap();
        assert!(VideoDataset::create(&other, 4, 2, 3).is_err());
        assert!(other.join("notes.txt").exists());
        // Nothing long enough: an error, and nothing left behind.
        let mut none = VideoDataset::create(&dir.join("none"), 4, 2, 3).unwrap();
        none.add_video("b.mp4", &a[..2 * frame], 2).unwrap();
        let e = none.finish(serde_json::json!({})).unwrap_err();
        assert!(e.to_string().contains("long enough"), "{e}");
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(left.len(), 2, "{left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
