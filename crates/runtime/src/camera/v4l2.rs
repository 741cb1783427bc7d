//! A Video4Linux2 device as a camera (cargo feature `v4l2`): mmap streaming on a background
//! thread into the [`Latest`] slot, so the loop gets the newest frame rather than the oldest of
//! the driver's queue.
//!
//! The device is asked for RGB24 at the configured size; drivers answer with what they can do,
//! so YUYV (most USB webcams) is converted and MJPEG decoded, and a different size is resized.
//! Building the feature needs libclang (the `v4l` crate generates its bindings with bindgen).

use super::latest::{End, Latest, Publisher};
use super::CameraError;
use crate::hal::{Camera, ErrorType};
use image::imageops::{self, FilterType};
use image::RgbImage;
use std::io::ErrorKind as IoKind;
use std::path::{Path, PathBuf};
use std::time::Duration;
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, Format, FourCC};

/// Driver buffers: enough to keep streaming while one is being converted.
const BUFFERS: u32 = 4;

/// Longest single wait in the capture thread, so it notices a dropped camera promptly.
const POLL: Duration = Duration::from_millis(250);

/// Pixel formats this source can turn into RGB24.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pixels {
    Rgb24,
    Yuyv,
    Mjpeg,
}

impl Pixels {
    fn of(fourcc: FourCC) -> Option<Pixels> {
        match &fourcc.repr {
            b"RGB3" => Some(Pixels::Rgb24),
            b"YUYV" => Some(Pixels::Yuyv),
            b"MJPG" => Some(Pixels::Mjpeg),
            _ => None,
        }
    }
}

/// A `hal::Camera` on a V4L2 capture device.
pub struct V4l2Source {
    latest: Latest,
    format: Format,
}

impl V4l2Source {
    /// Opens `device`, negotiates a format and starts streaming; errors name the device and the
    /// step that failed (open, format, streaming).
    pub fn open(
        device: &Path,
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<V4l2Source, CameraError> {
        let fail = |action: &'static str, message: String| CameraError::Device {
            device: device.to_owned(),
            action,
            message,
        };
        let (latest, publisher) =
            Latest::new(device.display().to_string(), width, height, deadline)?;
        let dev = Device::with_path(device).map_err(|e| fail("open", e.to_string()))?;
        let mut format = dev
            .format()
            .map_err(|e| fail("get format", e.to_string()))?;
        for fourcc in [b"RGB3", b"YUYV", b"MJPG"] {
            let wanted = Format::new(width, height, FourCC::new(fourcc));
            format = dev
                .set_format(&wanted)
                .map_err(|e| fail("set format", e.to_string()))?;
            if Pixels::of(format.fourcc).is_some() {
                break;
            }
        }
        let Some(pixels) = Pixels::of(format.fourcc) else {
            return Err(fail(
                "set format",
                format!(
                    "driver offers {} only; RGB3, YUYV or MJPG needed",
                    format.fourcc
                ),
            ));
        };
        if format.width == 0 || format.height == 0 {
            return Err(fail(
                "set format",
                format!("driver chose {}x{}", format.width, format.height),
            ));
        }
        let mut stream = Stream::with_buffers(&dev, Type::VideoCapture, BUFFERS)
            .map_err(|e| fail("request buffers", e.to_string()))?;
        stream.set_timeout(POLL.min(deadline));
        let converter = Converter::new(format, pixels, width, height);
        let path = device.to_owned();
        std::thread::Builder::new()
            .name(format!("camera {}", device.display()))
            .spawn(move || pump(dev, stream, converter, publisher, path))
            .map_err(|e| fail("start capture thread", e.to_string()))?;
        Ok(V4l2Source { latest, format })
    }

    /// The format the driver agreed to (before conversion and resizing).
    pub fn format(&self) -> &Format {
        &self.format
    }
}

impl ErrorType for V4l2Source {
    type Error = CameraError;
}

impl Camera for V4l2Source {
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), CameraError> {
        self.latest.capture(frame)
    }

    /// Only a frame dequeued at or after `not_before`.
    fn capture_after(
        &mut self,
        frame: &mut RgbImage,
        not_before: std::time::Instant,
    ) -> Result<(), CameraError> {
        self.latest.capture_after(frame, Some(not_before))
    }
}

/// The capture thread. `_dev` keeps the device open as long as the stream uses it.
fn pump(
    _dev: Device,
    mut stream: Stream<'static>,
    mut converter: Converter,
    publisher: Publisher,
    device: PathBuf,
) {
    let mut buf = vec![0u8; converter.out_len()];
    loop {
        match CaptureStream::next(&mut stream) {
            Ok((bytes, meta)) => {
                let used = (meta.bytesused as usize).min(bytes.len());
                if let Err(message) = converter.convert(&bytes[..used], &mut buf) {
                    let what = format!("{}: bad frame: {message}", device.display());
                    return publisher.finish(End::Failed(what));
                }
                if !publisher.publish(&mut buf) {
                    return;
                }
            }
            // No frame within POLL: the consumer's own deadline decides; check it is still there.
            Err(e) if e.kind() == IoKind::TimedOut => {
                if publisher.is_closed() {
                    return;
                }
            }
            Err(e) if e.kind() == IoKind::Interrupted => {}
            Err(e) => return publisher.finish(End::Failed(format!("dequeue failed: {e}"))),
        }
    }
}

/// Driver pixels to RGB24 of the configured size; buffers are allocated once.
struct Converter {
    format: Format,
    pixels: Pixels,
    native: RgbImage,
    width: u32,
    height: u32,
}

impl Converter {
    fn new(format: Format, pixels: Pixels, width: u32, height: u32) -> Converter {
        Converter {
            format,
            pixels,
            native: RgbImage::new(format.width, format.height),
            width,
            height,
        }
    }

    fn out_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    fn convert(&mut self, bytes: &[u8], out: &mut [u8]) -> Result<(), String> {
        let (w, h) = (self.format.width as usize, self.format.height as usize);
        match self.pixels {
            Pixels::Rgb24 => {
                let stride = (self.format.stride as usize).max(w * 3);
                check_len(bytes, stride * (h - 1) + w * 3)?;
                for (y, row) in self.native.chunks_exact_mut(w * 3).enumerate() {
                    row.copy_from_slice(&bytes[y * stride..y * stride + w * 3]);
                }
            }
            Pixels::Yuyv => {
                let stride = (self.format.stride as usize).max(w * 2);
                check_len(bytes, stride * (h - 1) + w * 2)?;
                for (y, row) in self.native.chunks_exact_mut(w * 3).enumerate() {
                    yuyv_row(&bytes[y * stride..y * stride + w * 2], row);
                }
            }
            Pixels::Mjpeg => {
                let image = image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
                    .map_err(|e| format!("MJPEG: {e}"))?
                    .into_rgb8();
                if image.dimensions() != self.native.dimensions() {
                    return Err(format!(
                        "MJPEG frame is {}x{}, the format said {w}x{h}",
                        image.width(),
                        image.height()
                    ));
                }
                self.native = image;
            }
        }
        if self.native.dimensions() == (self.width, self.height) {
            out.copy_from_slice(&self.native);
        } else {
            let resized =
                imageops::resize(&self.native, self.width, self.height, FilterType::Triangle);
            out.copy_from_slice(&resized);
        }
        Ok(())
    }
}

fn check_len(bytes: &[u8], needed: usize) -> Result<(), String> {
    if bytes.len() < needed {
        Err(format!("got {} bytes, need {needed}", bytes.len()))
    } else {
        Ok(())
    }
}

/// One row of YUYV (Y0 U Y1 V per two pixels) to RGB24, BT.601 limited range.
fn yuyv_row(yuyv: &[u8], rgb: &mut [u8]) {
    for (pair, out) in yuyv.chunks_exact(4).zip(rgb.chunks_exact_mut(6)) {
        let (u, v) = (pair[1] as i32 - 128, pair[3] as i32 - 128);
        for (k, y) in [pair[0], pair[2]].into_iter().enumerate() {
            let c = 298 * (y as i32 - 16);
            let px = &mut out[k * 3..k * 3 + 3];
            px[0] = ((c + 409 * v + 128) >> 8).clamp(0, 255) as u8;
            px[1] = ((c - 100 * u - 208 * v + 128) >> 8).clamp(0, 255) as u8;
            px[2] = ((c + 516 * u + 128) >> 8).clamp(0, 255) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_grey_and_white() {
        let mut rgb = [0u8; 6];
        yuyv_row(&[16, 128, 235, 128], &mut rgb);
        assert_eq!(rgb, [0, 0, 0, 255, 255, 255]);
    }
}
