//! Camera sources for the real robot: where `hal::Camera` frames come from when the backend
//! is not the simulator.
//!
//! A source is chosen by configuration (`[camera.source]`), not by code, so the same binary
//! runs against a USB camera, a recorded folder or a test pipe:
//! - `stdin`: frames on standard input (`ffmpeg ... -f yuv4mpegpipe - | vmsr ...`);
//! - `command`: a child process writing frames to its stdout, in its own process group
//!   (ended with the source);
//! - `folder`: PNG/JPEG images replayed in file-name order, optionally looped;
//! - `v4l2`: a Video4Linux2 device, with the cargo feature `v4l2`;
//! - `sim`: the simulator's renderer, which needs the world and the robot's pose, so the caller
//!   builds it (`vmsr_sim::camera::SimCamera`); [`RobotCamera::open`] refuses it.
//!
//! Frame size comes from `[camera] width`/`height`; every source delivers exactly that size.
//! Streamed sources keep only the newest frame, so a slow tick never reads a stale one, and
//! the control loop takes only a frame that began arriving after the last move ended.
//!
//! A stream's `format` is `y4m` (YUV4MPEG2, recommended: it states its size, checked against
//! the config, and marks every frame, so a wrong size or a lost byte is an error) or `rgb24`
//! (raw, the default for old configs: no framing, so a source of the wrong size cannot be told
//! from a right one).
//!
//! ```toml
//! [camera.source]
//! kind = "command"
//! program = "ffmpeg"
//! args = ["-f", "v4l2", "-i", "/dev/video0", "-pix_fmt", "yuv420p", "-s", "80x60",
//!         "-f", "yuv4mpegpipe", "-"]
//! format = "y4m"
//! deadline_ms = 200
//! ```

mod command;
mod error;
mod folder;
mod latest;
mod raw;
mod robot;
#[cfg(feature = "v4l2")]
mod v4l2;
mod y4m;

pub use command::CommandSource;
pub use error::CameraError;
pub use folder::FolderSource;
pub use raw::RawRgbSource;
pub use robot::RobotCamera;
#[cfg(feature = "v4l2")]
pub use v4l2::V4l2Source;

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Duration;

/// Frame deadline when `deadline_ms` is not given: a bit over two frames at 10 fps.
pub const DEFAULT_DEADLINE_MS: u64 = 200;

/// Longest accepted deadline: past this a stalled camera would freeze the robot mid-run.
pub const MAX_DEADLINE_MS: u64 = 10_000;

fn default_deadline_ms() -> u64 {
    DEFAULT_DEADLINE_MS
}

fn default_device() -> PathBuf {
    "/dev/video0".into()
}

/// How a streamed source's bytes are framed (`format` under `[camera.source]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StreamFormat {
    /// Raw RGB24, `width * height * 3` bytes a frame, no header (`ffmpeg -f rawvideo`).
    #[default]
    Rgb24,
    /// YUV4MPEG2 (`ffmpeg -f yuv4mpegpipe`): sized, marked frames. Recommended.
    Y4m,
}

/// Where camera frames come from (`[camera.source]`, tagged by `kind`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum CameraSource {
    /// The simulator's renderer (built by the caller, see the module doc); the default.
    /// A struct variant, not a unit one, so serde refuses unknown keys beside `kind = "sim"`.
    Sim {},
    /// Frames on standard input, y4m or raw RGB24.
    Stdin {
        /// How long `capture` waits for a new frame before a `Timeout` error.
        #[serde(default = "default_deadline_ms")]
        deadline_ms: u64,
        #[serde(default)]
        format: StreamFormat,
    },
    /// A child process writing frames to its stdout; its process group is killed when the
    /// camera drops.
    Command {
        /// The program to run (looked up on `PATH`), without a shell.
        program: String,
        #[serde(default)]
        args: Vec<String>,
        #[serde(default = "default_deadline_ms")]
        deadline_ms: u64,
        #[serde(default)]
        format: StreamFormat,
    },
    /// PNG/JPEG images replayed in file-name (byte) order, resized to the frame size.
    Folder {
        path: PathBuf,
        /// Start again from the first image instead of ending with `Disconnected`.
        #[serde(default, rename = "loop")]
        looped: bool,
    },
    /// A Video4Linux2 capture device (cargo feature `v4l2`).
    V4l2 {
        #[serde(default = "default_device")]
        device: PathBuf,
        #[serde(default = "default_deadline_ms")]
        deadline_ms: u64,
    },
}

impl Default for CameraSource {
    fn default() -> Self {
        CameraSource::Sim {}
    }
}

impl CameraSource {
    /// The `kind` tag as written in the config.
    pub fn kind(&self) -> &'static str {
        match self {
            CameraSource::Sim {} => "sim",
            CameraSource::Stdin { .. } => "stdin",
            CameraSource::Command { .. } => "command",
            CameraSource::Folder { .. } => "folder",
            CameraSource::V4l2 { .. } => "v4l2",
        }
    }

    /// The frame deadline of a streamed source; `None` for `sim` and `folder`, which never wait.
    pub fn deadline(&self) -> Option<Duration> {
        match self {
            CameraSource::Stdin { deadline_ms, .. }
            | CameraSource::Command { deadline_ms, .. }
            | CameraSource::V4l2 { deadline_ms, .. } => Some(Duration::from_millis(*deadline_ms)),
            CameraSource::Sim {} | CameraSource::Folder { .. } => None,
        }
    }

    /// Range checks serde cannot do; the error names the key under `camera.source`.
    pub fn validate(&self) -> Result<(), CameraError> {
        match self {
            CameraSource::Sim {} => Ok(()),
            CameraSource::Stdin { deadline_ms, .. } => check_deadline(*deadline_ms),
            CameraSource::Command {
                program,
                deadline_ms,
                ..
            } => {
                if program.trim().is_empty() {
                    return Err(CameraError::Config {
                        key: "camera.source.program",
                        value: format!("{program:?}"),
                        expected: "expected a program name or path",
                    });
                }
                check_deadline(*deadline_ms)
            }
            CameraSource::Folder { path, .. } => {
                if path.as_os_str().is_empty() {
                    return Err(CameraError::Config {
                        key: "camera.source.path",
                        value: "\"\"".into(),
                        expected: "expected a folder of PNG or JPEG images",
                    });
                }
                Ok(())
            }
            CameraSource::V4l2 {
                device,
                deadline_ms,
            } => {
                if device.as_os_str().is_empty() {
                    return Err(CameraError::Config {
                        key: "camera.source.device",
                        value: "\"\"".into(),
                        expected: "expected a device path such as /dev/video0",
                    });
                }
                check_deadline(*deadline_ms)
            }
        }
    }
}

fn check_deadline(deadline_ms: u64) -> Result<(), CameraError> {
    if (1..=MAX_DEADLINE_MS).contains(&deadline_ms) {
        Ok(())
    } else {
        Err(CameraError::Config {
            key: "camera.source.deadline_ms",
            value: deadline_ms.to_string(),
            expected: "expected 1..=10000 ms",
        })
    }
}

/// Checks a frame size and returns its byte length; shared by every source.
pub(crate) fn frame_len(width: u32, height: u32) -> Result<usize, CameraError> {
    let check = |v: u32, key: &'static str| {
        if (1..=8192).contains(&v) {
            Ok(())
        } else {
            Err(CameraError::Config {
                key,
                value: v.to_string(),
                expected: "expected 1..=8192 pixels",
            })
        }
    };
    check(width, "camera.width")?;
    check(height, "camera.height")?;
    Ok(width as usize * height as usize * 3)
}

/// Makes `frame` exactly `width` x `height` (the `hal::Camera` convention: the camera sets the
/// size); allocates only when the size differs.
pub(crate) fn fit_frame(frame: &mut image::RgbImage, width: u32, height: u32) {
    if frame.dimensions() != (width, height) {
        *frame = image::RgbImage::new(width, height);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<CameraSource, String> {
        toml::from_str::<CameraSource>(text).map_err(|e| e.to_string())
    }

    #[test]
    fn defaults_fill_in() {
        let s = parse("kind = \"command\"\nprogram = \"cat\"").unwrap();
        assert_eq!(
            s,
            CameraSource::Command {
                program: "cat".into(),
                args: vec![],
                deadline_ms: DEFAULT_DEADLINE_MS,
                format: StreamFormat::Rgb24,
            }
        );
        assert_eq!(
            parse("kind = \"v4l2\"").unwrap().deadline(),
            Some(Duration::from_millis(200))
        );
        let f = parse("kind = \"folder\"\npath = \"x\"\nloop = true").unwrap();
        assert_eq!(
            f,
            CameraSource::Folder {
                path: "x".into(),
                looped: true
            }
        );
        assert_eq!(parse("kind = \"sim\"").unwrap(), CameraSource::Sim {});
    }

    #[test]
    fn unknown_key_is_refused_in_every_variant() {
        for text in [
            "kind = \"sim\"\nwidth = 3",
            "kind = \"stdin\"\nwidth = 3",
            "kind = \"v4l2\"\nwidth = 3",
        ] {
            let e = parse(text).unwrap_err();
            assert!(e.contains("width"), "{text}: {e}");
        }
    }

    #[test]
    fn unknown_kind_is_refused() {
        let e = parse("kind = \"webcam\"").unwrap_err();
        assert!(e.contains("webcam"), "{e}");
    }

    #[test]
    fn zero_deadline_names_key() {
        let s = parse("kind = \"stdin\"\ndeadline_ms = 0").unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("camera.source.deadline_ms"), "{e}");
    }

    #[test]
    fn frame_len_checks_size() {
        assert_eq!(frame_len(80, 60).unwrap(), 14_400);
        let e = frame_len(80, 0).unwrap_err().to_string();
        assert!(e.contains("camera.height"), "{e}");
    }
}
