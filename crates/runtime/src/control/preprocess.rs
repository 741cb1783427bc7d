//! Camera frame → model input: resize to the model's size (only when it differs), normalise
//! `(pixel/255 - mean[c]) / std[c]`, and lay out as NCHW, writing into the caller's buffer.

use crate::nets::InputSpec;
use image::RgbImage;

/// Why a frame could not be turned into a model input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PreprocessError {
    #[error(
        "model input buffer holds {found} values, a {width}x{height} RGB frame needs {expected}"
    )]
    BufferLength {
        width: usize,
        height: usize,
        expected: usize,
        found: usize,
    },
    #[error("raw {width}x{height} RGB frame needs {expected} bytes, found {found}")]
    FrameLength {
        width: u32,
        height: u32,
        expected: usize,
        found: usize,
    },
    #[error("empty camera frame ({width}x{height})")]
    EmptyFrame { width: u32, height: u32 },
}

/// Turns frames into one model's input, with the per-channel constants folded once.
#[derive(Clone, Debug)]
pub struct Preprocessor {
    spec: InputSpec,
    /// `scale[c] = 1 / (255 std[c])`, `offset[c] = -mean[c] / std[c]`.
    scale: [f32; 3],
    offset: [f32; 3],
}

impl Preprocessor {
    pub fn new(spec: InputSpec) -> Preprocessor {
        let mut scale = [0f32; 3];
        let mut offset = [0f32; 3];
        for c in 0..3 {
            scale[c] = 1.0 / (255.0 * spec.std[c]);
            offset[c] = -spec.mean[c] / spec.std[c];
        }
        Preprocessor {
            spec,
            scale,
            offset,
        }
    }

    pub fn spec(&self) -> &InputSpec {
        &self.spec
    }

    /// Writes `frame` into `dst` ([3,H,W] for one batch row). A frame of the model's size is
    /// read directly; any other size is resized first (Triangle filter; this allocates, so
    /// give the camera the model's size on the robot).
    pub fn write(&self, frame: &RgbImage, dst: &mut [f32]) -> Result<(), PreprocessError> {
        let (w, h) = (self.spec.width, self.spec.height);
        let plane = w * h;
        if dst.len() != 3 * plane {
            return Err(PreprocessError::BufferLength {
                width: w,
                height: h,
                expected: 3 * plane,
                found: dst.len(),
            });
        }
        if frame.width() == 0 || frame.height() == 0 {
            return Err(PreprocessError::EmptyFrame {
                width: frame.width(),
                height: frame.height(),
            });
        }
        if frame.width() as usize == w && frame.height() as usize == h {
            self.write_same_size(frame.as_raw(), dst);
        } else {
            let resized = image::imageops::resize(
                frame,
                w as u32,
                h as u32,
                image::imageops::FilterType::Triangle,
            );
            self.write_same_size(resized.as_raw(), dst);
        }
        Ok(())
    }

    /// As [`Preprocessor::write`] for a raw interleaved RGB frame (`width` x `height`, row 0 at
    /// the top), as stored in the datasets' `.npy` shards.
    pub fn write_rgb(
        &self,
        rgb: &[u8],
        width: u32,
        height: u32,
        dst: &mut [f32],
    ) -> Result<(), PreprocessError> {
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected || expected == 0 {
            return Err(PreprocessError::FrameLength {
                width,
                height,
                expected,
                found: rgb.len(),
            });
        }
        if width as usize == self.spec.width && height as usize == self.spec.height {
            let plane = self.spec.width * self.spec.height;
            if dst.len() != 3 * plane {
                return Err(PreprocessError::BufferLength {
                    width: self.spec.width,
                    height: self.spec.height,
                    expected: 3 * plane,
                    found: dst.len(),
                });
            }
            self.write_same_size(rgb, dst);
            return Ok(());
        }
        let frame = RgbImage::from_raw(width, height, rgb.to_vec()).ok_or(
            PreprocessError::FrameLength {
                width,
                height,
                expected,
                found: rgb.len(),
            },
        )?;
        self.write(&frame, dst)
    }

    /// Interleaved RGB of exactly the model size → planar normalised.
    fn write_same_size(&self, rgb: &[u8], dst: &mut [f32]) {
        let plane = self.spec.width * self.spec.height;
        let (r, rest) = dst.split_at_mut(plane);
        let (g, b) = rest.split_at_mut(plane);
        let [sr, sg, sb] = self.scale;
        let [or, og, ob] = self.offset;
        for (i, px) in rgb.chunks_exact(3).enumerate().take(plane) {
            r[i] = px[0] as f32 * sr + or;
            g[i] = px[1] as f32 * sg + og;
            b[i] = px[2] as f32 * sb + ob;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(w: usize, h: usize) -> InputSpec {
        InputSpec {
            height: h,
            width: w,
            mean: [0.5, 0.25, 0.0],
            std: [0.5, 0.25, 1.0],
        }
    }

    #[test]
    fn normalises_into_planar_layout() {
        let mut frame = RgbImage::new(2, 1);
        frame.put_pixel(0, 0, image::Rgb([255, 0, 51]));
        frame.put_pixel(1, 0, image::Rgb([0, 255, 255]));
        let mut dst = vec![0.0; 6];
        Preprocessor::new(spec(2, 1))
            .write(&frame, &mut dst)
            .unwrap();
        let expected = [1.0, -1.0, -1.0, 3.0, 0.2, 1.0];
        for (d, e) in dst.iter().zip(expected) {
            assert!((d - e).abs() < 1e-5, "{dst:?}");
        }
    }

    #[test]
    fn resizes_other_sizes_and_checks_buffer() {
        let frame = RgbImage::from_pixel(8, 6, image::Rgb([255, 255, 255]));
        let p = Preprocessor::new(spec(4, 3));
        let mut dst = vec![0.0; 36];
        p.write(&frame, &mut dst).unwrap();
        assert!((dst[0] - 1.0).abs() < 1e-5);
        let mut short = vec![0.0; 5];
        assert!(matches!(
            p.write(&frame, &mut short),
            Err(PreprocessError::BufferLength { expected: 36, .. })
        ));
    }
}
