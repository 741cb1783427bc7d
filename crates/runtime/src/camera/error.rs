//! Why a camera source refused to open or to deliver a frame. Every variant names the source
//! (stdin, the program, the folder, the file or the device) and what was expected, and maps to
//! an [`ErrorKind`] so the control loop can retry a timeout and stop on a disconnect.

use crate::hal::ErrorKind;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// A `[camera.source]` key is out of range.
    #[error("camera source key `{key}` = {value}: {expected}")]
    Config {
        key: &'static str,
        value: String,
        expected: &'static str,
    },

    /// `kind = "sim"` is rendered by the simulator, which needs the world and the robot's pose.
    #[error("the `sim` camera source is built by the caller (vmsr_sim::camera::SimCamera), not by RobotCamera")]
    SimSource,

    /// The source exists in the config but this binary was built without its cargo feature.
    #[error("camera source `{kind}` needs vmsr built with `--features {feature}`")]
    FeatureMissing {
        kind: &'static str,
        feature: &'static str,
    },

    #[error("cannot start camera program `{program}`: {source}")]
    Spawn {
        program: String,
        source: std::io::Error,
    },

    /// No frame newer than the last one arrived within the deadline.
    #[error("{source_name}: no new frame within {deadline_ms} ms ({frames} frames so far)")]
    Timeout {
        source_name: String,
        deadline_ms: u64,
        frames: u64,
    },

    /// Frames came, but none whose first byte arrived after the last move ended.
    #[error("{source_name}: no frame captured after the last move ended within {deadline_ms} ms ({skipped} older frames skipped)")]
    Stale {
        source_name: String,
        deadline_ms: u64,
        skipped: u64,
    },

    /// The bytes are not a valid stream of the configured format and size.
    #[error("{source_name}: bad stream after {frames} frames: {reason}")]
    BadStream {
        source_name: String,
        frames: u64,
        reason: String,
    },

    /// The stream ended (EOF, read error, child exited); `reason` says how.
    #[error("{source_name} disconnected after {frames} frames: {reason}")]
    Disconnected {
        source_name: String,
        frames: u64,
        reason: String,
    },

    /// The stream ended inside a frame: the bytes that did arrive are not a frame.
    #[error(
        "{source_name}: stream ended inside frame {}: got {got} of {expected} bytes \
         ({width}x{height} RGB24)", frames + 1
    )]
    PartialFrame {
        source_name: String,
        frames: u64,
        got: usize,
        expected: usize,
        width: u32,
        height: u32,
    },

    /// A folder replay without `loop` has shown every image.
    #[error("folder {path}: replay finished after {frames} frames")]
    ReplayFinished { path: PathBuf, frames: u64 },

    #[error("cannot list camera folder {path}: {source}")]
    ListFolder {
        path: PathBuf,
        source: std::io::Error,
    },

    #[error("camera folder {path} holds no PNG or JPEG images (*.png, *.jpg, *.jpeg)")]
    EmptyFolder { path: PathBuf },

    /// An image in a replay folder could not be read or decoded.
    #[error("cannot decode camera image {path}: {message}")]
    Decode { path: PathBuf, message: String },

    /// A Video4Linux2 device refused a request (open, format, streaming, dequeue).
    #[error("video device {device}: {action}: {message}")]
    Device {
        device: PathBuf,
        action: &'static str,
        message: String,
    },
}

impl crate::hal::Error for CameraError {
    fn kind(&self) -> ErrorKind {
        match self {
            CameraError::Timeout { .. } | CameraError::Stale { .. } => ErrorKind::Timeout,
            CameraError::Disconnected { .. } | CameraError::ReplayFinished { .. } => {
                ErrorKind::Disconnected
            }
            CameraError::PartialFrame { .. }
            | CameraError::BadStream { .. }
            | CameraError::Decode { .. } => ErrorKind::Protocol,
            CameraError::Config { .. }
            | CameraError::SimSource
            | CameraError::FeatureMissing { .. }
            | CameraError::Spawn { .. }
            | CameraError::ListFolder { .. }
            | CameraError::EmptyFolder { .. }
            | CameraError::Device { .. } => ErrorKind::Other,
        }
    }
}
