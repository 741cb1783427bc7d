//! Replay of a folder of PNG/JPEG images as a camera, for bench tests and recorded runs.
//!
//! Images are shown in file-name order (byte order: number frames with leading zeros), one per
//! capture, resized to the frame size. Decoding happens at capture time, so a long recording
//! costs no memory up front; it allocates per frame, which is fine off the robot's real-time
//! path.

use super::{fit_frame, frame_len, CameraError};
use crate::hal::{Camera, ErrorType};
use image::imageops::{self, FilterType};
use image::RgbImage;
use std::path::{Path, PathBuf};

/// A `hal::Camera` that replays image files.
pub struct FolderSource {
    folder: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    looped: bool,
    frames: u64,
    width: u32,
    height: u32,
}

impl FolderSource {
    /// Lists the images in `folder` (`*.png`, `*.jpg`, `*.jpeg`, any case; other files are
    /// ignored). An unreadable folder, or one without images, is an error naming it.
    pub fn open(
        folder: &Path,
        looped: bool,
        width: u32,
        height: u32,
    ) -> Result<FolderSource, CameraError> {
        frame_len(width, height)?;
        let list_err = |source| CameraError::ListFolder {
            path: folder.to_owned(),
            source,
        };
        let mut files = Vec::new();
        for entry in std::fs::read_dir(folder).map_err(list_err)? {
            let path = entry.map_err(list_err)?.path();
            if is_image(&path) && path.is_file() {
                files.push(path);
            }
        }
        if files.is_empty() {
            return Err(CameraError::EmptyFolder {
                path: folder.to_owned(),
            });
        }
        files.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
        Ok(FolderSource {
            folder: folder.to_owned(),
            files,
            next: 0,
            looped,
            frames: 0,
            width,
            height,
        })
    }

    /// The images in replay order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Frames delivered so far (across loops).
    pub fn frames(&self) -> u64 {
        self.frames
    }
}

fn is_image(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    ["png", "jpg", "jpeg"]
        .iter()
        .any(|known| ext.eq_ignore_ascii_case(known))
}

/// Reads and decodes one file; the format is sniffed from its bytes, not trusted from its name.
fn decode(path: &Path) -> Result<RgbImage, CameraError> {
    let decode_err = |message: String| CameraError::Decode {
        path: path.to_owned(),
        message,
    };
    let image = image::ImageReader::open(path)
        .map_err(|e| decode_err(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| decode_err(e.to_string()))?
        .decode()
        .map_err(|e| decode_err(e.to_string()))?;
    Ok(image.into_rgb8())
}

impl ErrorType for FolderSource {
    type Error = CameraError;
}

impl Camera for FolderSource {
    /// The next image, resized to the source's size; `Disconnected` once a non-looping replay
    /// has shown every file, `Protocol` for a file that does not decode (the replay moves on).
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), CameraError> {
        if self.next == self.files.len() {
            if !self.looped {
                return Err(CameraError::ReplayFinished {
                    path: self.folder.clone(),
                    frames: self.frames,
                });
            }
            self.next = 0;
        }
        let path = &self.files[self.next];
        self.next += 1;
        let image = decode(path)?;
        fit_frame(frame, self.width, self.height);
        if image.dimensions() == (self.width, self.height) {
            frame.copy_from_slice(&image);
        } else {
            let resized = imageops::resize(&image, self.width, self.height, FilterType::Triangle);
            frame.copy_from_slice(&resized);
        }
        self.frames += 1;
        Ok(())
    }
}
