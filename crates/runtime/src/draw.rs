//! Pixel drawing for the pictures a run leaves (the report on the robot, the top-down maps in
//! the simulator): clipped points, rectangles, discs and thick segments on an `RgbImage`.
//! Plain loops on the `image` crate's buffer, so the robot build draws without a plotting
//! library.

use image::{Rgb, RgbImage};

/// Colours for things numbered 0, 1, 2, ... (subroutines, trajectories), cycled past eight: a
/// qualitative palette that reads on light floors.
pub const PALETTE: [[u8; 3]; 8] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
    [140, 86, 75],
    [227, 119, 194],
];

/// Colour `n` of [`PALETTE`].
pub fn palette(n: usize) -> Rgb<u8> {
    Rgb(PALETTE[n % PALETTE.len()])
}

/// One pixel; nothing where it falls outside the picture.
pub fn put(img: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, colour);
    }
}

/// A `w` x `h` rectangle from (`x`, `y`), clipped.
pub fn fill(img: &mut RgbImage, x: i64, y: i64, w: i64, h: i64, colour: Rgb<u8>) {
    for yy in y..y + h {
        for xx in x..x + w {
            put(img, xx, yy, colour);
        }
    }
}

/// A disc of radius `r` pixels, clipped.
pub fn dot(img: &mut RgbImage, (cx, cy): (f32, f32), r: f32, colour: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if (dx * dx + dy * dy) as f32 <= r * r {
                put(img, cx as i64 + dx, cy as i64 + dy, colour);
            }
        }
    }
}

/// A thick segment: dots of radius `thickness / 2` every half pixel along it (nothing for a
/// segment with a non-finite end).
pub fn line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), thickness: f32, colour: Rgb<u8>) {
    let length = (b.0 - a.0).hypot(b.1 - a.1);
    if !length.is_finite() {
        return;
    }
    let n = (length * 2.0).ceil().max(1.0) as usize;
    for s in 0..=n {
        let t = s as f32 / n as f32;
        dot(
            img,
            (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)),
            thickness / 2.0,
            colour,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawing_is_clipped_to_the_picture() {
        let mut img = RgbImage::new(4, 3);
        let c = Rgb([9, 8, 7]);
        fill(&mut img, -2, -2, 10, 10, c);
        assert!(img.pixels().all(|p| *p == c));
        let mut img = RgbImage::new(5, 5);
        line(&mut img, (-10.0, 2.0), (20.0, 2.0), 1.0, c);
        assert!((0..5).all(|x| *img.get_pixel(x, 2) == c));
        assert_eq!(*img.get_pixel(0, 0), Rgb([0, 0, 0]));
        line(&mut img, (0.0, 0.0), (f32::NAN, 1.0), 1.0, c);
        dot(&mut img, (2.0, 2.0), 0.0, c);
    }
}
