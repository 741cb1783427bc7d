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

/// Largest replayed image, pixels per side: far above any camera, and with [`MAX_PIXELS`]
/// a bound on what one decode allocates whatever the header claims.
const MAX_SIDE: u32 = 16_384;
/// Largest replayed image in all (64 megapixels).
const MAX_PIXELS: u64 = 1 << 26;

/// Reads and decodes one file; the format is sniffed from its bytes, not trusted from its name.
/// The file is read size-bounded (a FIFO or device put in the folder since it was listed is
/// refused), and the header's size is checked before decoding.
fn decode(path: &Path) -> Result<RgbImage, CameraError> {
    let decode_err = |message: String| CameraError::Decode {
        path: path.to_owned(),
        message,
    };
    let bytes = crate::input::read_bounded(path, crate::input::IMAGE_LIMIT, "a camera image")
        .map_err(|e| match e {
            crate::input::InputError::Io { cause, .. } => decode_err(cause.to_string()),
            other => decode_err(other.to_string()),
        })?;
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
            .with_guessed_format()
            .map_err(|e| decode_err(e.to_string()))
    };
    // The header alone, without the decoder's own limits: the size is refused here, by name.
    let mut header = reader()?;
    header.no_limits();
    let (w, h) = header
        .into_dimensions()
        .map_err(|e| decode_err(e.to_string()))?;
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE || u64::from(w) * u64::from(h) > MAX_PIXELS
    {
        return Err(decode_err(format!(
            "image is {w} x {h} pixels; expected 1..={MAX_SIDE} per side and at most {MAX_PIXELS} in all"
        )));
    }
    let mut reader = reader()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    // A 16-bit RGBA decode of the largest image, and its 8-bit RGB copy.
    limits.max_alloc = Some(8 * MAX_PIXELS + 3 * MAX_PIXELS);
    reader.limits(limits);
    // A decoder's panic on hostile bytes is a refused frame, not a crash.
    let image = crate::nets::model::guarded(|| reader.decode())
        .map_err(decode_err)?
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
