//! RGB frames from any byte stream (stdin, a child's stdout): raw RGB24, or YUV4MPEG2 (y4m,
//! see [`super::y4m`]), which states its size and marks every frame, and is recommended.
//!
//! A background thread reads whole frames as fast as they come into the [`Latest`] slot, so
//! the pipe never backs up with stale frames while the control loop thinks.

use super::latest::{End, Latest, Publisher};
use super::y4m::{self, Y4mError};
use super::{CameraError, StreamFormat};
use crate::hal::{Camera, ErrorType};
use image::RgbImage;
use std::io::{ErrorKind as IoKind, Read};
use std::time::{Duration, Instant};

/// A `hal::Camera` over a stream of `width * height * 3`-byte RGB24 frames, or of y4m frames
/// of that size (converted to RGB24).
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
    /// Starts the reader thread on raw RGB24 `input`. `name` is used in messages (`stdin`,
    /// the program).
    pub fn new<R: Read + Send + 'static>(
        input: R,
        name: impl Into<String>,
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<RawRgbSource, CameraError> {
        RawRgbSource::with_format(input, StreamFormat::Rgb24, name, width, height, deadline)
    }

    /// Starts the reader thread on `input` in `format`.
    pub fn with_format<R: Read + Send + 'static>(
        input: R,
        format: StreamFormat,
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
            .spawn(move || match format {
                StreamFormat::Rgb24 => pump(input, publisher, len),
                StreamFormat::Y4m => pump_y4m(input, publisher, width, height),
            })
            .map_err(|e| CameraError::Disconnected {
                source_name: name,
                frames: 0,
                reason: format!("cannot start reader thread: {e}"),
            })?;
        Ok(RawRgbSource { latest })
    }

    /// Frames in `format` on this process's standard input.
    pub fn stdin(
        format: StreamFormat,
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<RawRgbSource, CameraError> {
        RawRgbSource::with_format(std::io::stdin(), format, "stdin", width, height, deadline)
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

    /// Only a frame whose first byte arrived at or after `not_before`.
    fn capture_after(
        &mut self,
        frame: &mut RgbImage,
        not_before: Instant,
    ) -> Result<(), CameraError> {
        self.latest.capture_after(frame, Some(not_before))
    }
}

/// The reader thread: whole frames into the slot until the stream ends or the consumer is gone.
fn pump<R: Read>(mut input: R, publisher: Publisher, len: usize) {
    let mut buf = vec![0u8; len];
    loop {
        let mut filled = 0;
        let mut stamp = Instant::now();
        while filled < len {
            match input.read(&mut buf[filled..]) {
                Ok(0) if filled == 0 => return publisher.finish(End::Eof),
                Ok(0) => return publisher.finish(End::Partial { got: filled }),
                Ok(n) => {
                    if filled == 0 {
                        stamp = Instant::now();
                    }
                    filled += n
                }
                Err(e) if e.kind() == IoKind::Interrupted => {}
                Err(e) => return publisher.finish(End::Failed(format!("read failed: {e}"))),
            }
        }
        if !publisher.publish_at(&mut buf, stamp) {
            return;
        }
    }
}

/// The y4m reader thread: the header checked against the configured size before any frame
/// buffer exists, then every frame's `FRAME` marker and length, converted to RGB24.
fn pump_y4m<R: Read>(mut input: R, publisher: Publisher, width: u32, height: u32) {
    let end = |e: Y4mError, what: String| match e {
        Y4mError::Eof => End::Eof,
        Y4mError::Io(e) => End::Failed(format!("read failed: {e}")),
        Y4mError::Bad(why) => End::Bad(why),
        Y4mError::Short { got, expected } => End::Bad(format!(
            "the stream ended inside {what}: got {got} of {expected} bytes"
        )),
    };
    let header = match y4m::read_stream_header(&mut input, width, height) {
        Ok(h) => h,
        Err(e) => return publisher.finish(end(e, "the stream header".into())),
    };
    let mut planes = vec![0u8; header.frame_len()];
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    let mut line = Vec::with_capacity(64);
    for n in 1u64.. {
        match y4m::read_frame(&mut input, &header, &mut line, &mut planes, n) {
            Ok(stamp) => {
                y4m::to_rgb(&header, &planes, &mut rgb);
                if !publisher.publish_at(&mut rgb, stamp) {
                    return;
                }
            }
            Err(e) => {
                let what = format!("frame {n} ({})", header.describe());
                return publisher.finish(end(e, what));
            }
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

    fn y4m(bytes: Vec<u8>) -> RawRgbSource {
        let deadline = Duration::from_millis(500);
        let input = std::io::Cursor::new(bytes);
        RawRgbSource::with_format(input, StreamFormat::Y4m, "test", W, H, deadline).unwrap()
    }

    #[test]
    fn y4m_frames_convert_and_a_lost_byte_is_caught_at_the_next_marker() {
        let header = b"YUV4MPEG2 W4 H2 F30:1 Ip A1:1 C420jpeg\n";
        let frame = |bytes: &mut Vec<u8>, luma: u8, len: usize| {
            bytes.extend_from_slice(b"FRAME\n");
            bytes.extend(std::iter::repeat_n(luma, 8));
            bytes.extend(std::iter::repeat_n(128, len - 8));
        };
        let mut bytes = header.to_vec();
        frame(&mut bytes, 235, 12);
        let mut cam = y4m(bytes);
        let mut img = RgbImage::new(W, H);
        cam.capture(&mut img).unwrap();
        assert!(img.iter().all(|&b| b == 255), "{img:?}");
        // A frame one byte short: the next marker is not where the header says.
        let mut bytes = header.to_vec();
        frame(&mut bytes, 16, 11);
        frame(&mut bytes, 16, 12);
        let mut cam = y4m(bytes);
        let e = (0..3).find_map(|_| cam.capture(&mut img).err()).unwrap();
        assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
        assert!(e.to_string().contains("expected a FRAME header"), "{e}");
    }

    #[test]
    fn y4m_of_another_size_is_refused_at_the_header() {
        let mut cam = y4m(b"YUV4MPEG2 W8 H2 C444\nFRAME\n".to_vec());
        let e = cam.capture(&mut RgbImage::new(W, H)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
        assert!(e.to_string().contains("8x2"), "{e}");
        let mut cam = y4m(b"YUV4MPEG2 W4 H2 C444\nFRAME\n\x01\x02".to_vec());
        let e = cam.capture(&mut RgbImage::new(W, H)).unwrap_err();
        assert!(e.to_string().contains("got 2 of 24 bytes"), "{e}");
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
