//! [`RobotCamera`]: one `hal::Camera` type for every configured source, so the binary can pick
//! the source from the config without boxing (`hal::Camera` has an associated error type,
//! which a `Box<dyn Camera>` would have to fix anyway).

use super::{CameraError, CameraSource, CommandSource, FolderSource, RawRgbSource};
use crate::hal::{Camera, ErrorType};
use image::RgbImage;
use std::time::Instant;

/// The camera built from a [`CameraSource`]; captures delegate to the concrete source.
pub enum RobotCamera {
    Stdin(RawRgbSource),
    Command(CommandSource),
    Folder(FolderSource),
    #[cfg(feature = "v4l2")]
    V4l2(super::V4l2Source),
}

impl RobotCamera {
    /// Validates `source` and opens it for `width` x `height` frames (`[camera] width/height`).
    ///
    /// `kind = "sim"` is refused with [`CameraError::SimSource`]: the simulator's camera needs
    /// the renderer and the robot's pose handle, so the caller builds
    /// `vmsr_sim::camera::SimCamera` itself.
    /// `kind = "v4l2"` without the cargo feature is refused with
    /// [`CameraError::FeatureMissing`].
    pub fn open(
        source: &CameraSource,
        width: u32,
        height: u32,
    ) -> Result<RobotCamera, CameraError> {
        source.validate()?;
        let deadline = source.deadline().unwrap_or_default();
        match source {
            CameraSource::Sim {} => Err(CameraError::SimSource),
            CameraSource::Stdin { format, .. } => {
                RawRgbSource::stdin(*format, width, height, deadline).map(RobotCamera::Stdin)
            }
            CameraSource::Command {
                program,
                args,
                format,
                ..
            } => CommandSource::spawn_with_format(program, args, *format, width, height, deadline)
                .map(RobotCamera::Command),
            CameraSource::Folder { path, looped } => {
                FolderSource::open(path, *looped, width, height).map(RobotCamera::Folder)
            }
            #[cfg(feature = "v4l2")]
            CameraSource::V4l2 { device, .. } => {
                super::V4l2Source::open(device, width, height, deadline).map(RobotCamera::V4l2)
            }
            #[cfg(not(feature = "v4l2"))]
            CameraSource::V4l2 { .. } => Err(CameraError::FeatureMissing {
                kind: "v4l2",
                feature: "v4l2",
            }),
        }
    }
}

impl ErrorType for RobotCamera {
    type Error = CameraError;
}

impl Camera for RobotCamera {
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), CameraError> {
        match self {
            RobotCamera::Stdin(s) => s.capture(frame),
            RobotCamera::Command(s) => s.capture(frame),
            RobotCamera::Folder(s) => s.capture(frame),
            #[cfg(feature = "v4l2")]
            RobotCamera::V4l2(s) => s.capture(frame),
        }
    }

    fn capture_after(
        &mut self,
        frame: &mut RgbImage,
        not_before: Instant,
    ) -> Result<(), CameraError> {
        match self {
            RobotCamera::Stdin(s) => s.capture_after(frame, not_before),
            RobotCamera::Command(s) => s.capture_after(frame, not_before),
            RobotCamera::Folder(s) => s.capture_after(frame, not_before),
            #[cfg(feature = "v4l2")]
            RobotCamera::V4l2(s) => s.capture_after(frame, not_before),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::{Error, ErrorKind};

    #[test]
    fn sim_is_built_by_the_caller() {
        let e = RobotCamera::open(&CameraSource::Sim {}, 80, 60)
            .err()
            .unwrap();
        assert!(matches!(e, CameraError::SimSource), "{e}");
        assert_eq!(e.kind(), ErrorKind::Other);
    }

    #[cfg(not(feature = "v4l2"))]
    #[test]
    fn v4l2_without_feature_says_so() {
        let source = CameraSource::V4l2 {
            device: "/dev/video0".into(),
            deadline_ms: 200,
        };
        let e = RobotCamera::open(&source, 80, 60)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("--features v4l2"), "{e}");
    }
}
