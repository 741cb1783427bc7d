//! Raw RGB24 frames from any byte stream (stdin, a child's stdout).
//!
//! A background thread reads whole frames as fast as they come into the [`Latest`] slot, so
//! the pipe never backs up with stale frames while the control loop thinks.

use super::latest::{End, Latest, Publisher};
use super::CameraError;
use crate::hal::{Camera, ErrorType};
use image::RgbImage;
use std::io::{ErrorKind as IoKind, Read};
use std::time::Duration;

/// A `hal::Camera` over a stream of `width * height * 3`-byte RGB24 frames.
///
/// `capture` returns the newest frame it has not returned before, waiting at most the deadline
/// for one (`Timeout` otherwise). Once the stream ends, frames already received are still
/// delivered, then every capture reports how it ended: `Disconnected` at a clean end or a read
/// error, a `PartialFrame` error (kind `Protocol`) naming the byte counts if it ended inside a
/// frame.
pub struct RawRgbSource {
    latest: Latest,
}

impl RawRgbSource {
    /// Starts the reader thread on `input`. `name` is used in messages (`stdin`, the program).
    pub fn new<R: Read + Send + 'static>(
        input: R,
        name: impl Into<String>,
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<RawRgbSource, CameraError> {
        let name = name.into();
        let (latest, publisher) = Latest::new(name.clone(), width, height, deadline)?;
        let len = latest.frame_len();
        // Detached: the thread ends when the stream does, or at the next frame after drop.
        std::thread::Builder::new()
            .name(format!("camera {name}"))
            .spawn(move || pump(input, publisher, len))
            .map_err(|e| CameraError::Disconnected {
                source_name: name,
                frames: 0,
                reason: format!("cannot start reader thread: {e}"),
            })?;
        Ok(RawRgbSource { latest })
    }

    /// Raw RGB24 frames on this process's standard input.
    pub fn stdin(width: u32, height: u32, deadline: Duration) -> Result<RawRgbSource, CameraError> {
        RawRgbSource::new(std::io::stdin(), "stdin", width, height, deadline)
    }

    pub fn name(&self) -> &str {
        self.latest.name()
    }

    pub fn deadline(&self) -> Duration {
        self.latest.deadline()
    }

    /// Whole frames read from the stream so far, counting those overtaken before a capture.
    pub fn frames_received(&self) -> u64 {
        self.latest.frames_received()
    }
}

impl ErrorType for RawRgbSource {
    type Error = CameraError;
}

impl Camera for RawRgbSource {
    /// Copies the newest unseen frame into `frame` (resized to the source's size if it differs).
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), CameraError> {
        self.latest.capture(frame)
    }
}

/// The reader thread: whole frames into the slot until the stream ends or the consumer is gone.
fn pump<R: Read>(mut input: R, publisher: Publisher, len: usize) {
    let mut buf = vec![0u8; len];
    loop {
        let mut filled = 0;
        while filled < len {
            match input.read(&mut buf[filled..]) {
                Ok(0) if filled == 0 => return publisher.finish(End::Eof),
                Ok(0) => return publisher.finish(End::Partial { got: filled }),
                Ok(n) => filled += n,
                Err(e) if e.kind() == IoKind::Interrupted => {}
                Err(e) => return publisher.finish(End::Failed(format!("read failed: {e}"))),
            }
        }
        if !publisher.publish(&mut buf) {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::{Error, ErrorKind};

    const W: u32 = 4;
    const H: u32 = 2;
    const LEN: usize = (W * H * 3) as usize;

    fn source(bytes: Vec<u8>) -> RawRgbSource {
        let deadline = Duration::from_millis(500);
        RawRgbSource::new(std::io::Cursor::new(bytes), "test", W, H, deadline).unwrap()
    }

    #[test]
    fn whole_frame_then_disconnected() {
        let bytes: Vec<u8> = (0..LEN as u8).collect();
        let mut cam = source(bytes.clone());
        let mut frame = RgbImage::new(1, 1);
        cam.capture(&mut frame).unwrap();
        assert_eq!(frame.dimensions(), (W, H));
        assert_eq!(frame.as_raw(), &bytes);
        let e = cam.capture(&mut frame).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    }

    #[test]
    fn partial_frame_names_counts() {
        let mut cam = source(vec![7; LEN + 5]);
        let mut frame = RgbImage::new(W, H);
        cam.capture(&mut frame).unwrap();
        assert!(frame.iter().all(|&b| b == 7));
        let e = cam.capture(&mut frame).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
        let msg = e.to_string();
        assert!(msg.contains("frame 2: got 5 of 24 bytes"), "{msg}");
    }
}
