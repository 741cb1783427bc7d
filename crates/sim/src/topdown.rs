//! Top-down pictures of a building with trajectories drawn on it, for people to look at.
//!
//! North is up (grid row 0, the southern edge, is the picture's bottom row). Walls are dark,
//! floors are tinted by region kind and id so rooms are told apart, door frames are orange,
//! washrooms blue. Each trajectory is a coloured polyline with a dot at its start.

use image::{Rgb, RgbImage};
use vmsr_runtime::map::grid::RegionKind;
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;

/// Pictures are scaled up by a whole factor until their longer side reaches this many pixels.
const MIN_LONG_SIDE_PX: usize = 600;

const WALL: Rgb<u8> = Rgb([40, 40, 46]);
const DOOR: Rgb<u8> = Rgb([230, 140, 40]);
const FURNITURE: Rgb<u8> = Rgb([150, 105, 70]);
/// Trajectory colours, cycled (a qualitative palette that reads on light floors).
const TRAJECTORY_COLOURS: [[u8; 3]; 8] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
    [140, 86, 75],
    [227, 119, 194],
];

/// The building seen from above with `trajectories` drawn on it.
pub fn draw(building: &Building, trajectories: &[&[Pose]]) -> RgbImage {
    let g = &building.grid;
    let (w, h) = (g.width().max(1), g.height().max(1));
    let scale = MIN_LONG_SIDE_PX.div_ceil(w.max(h)).max(1);
    let mut img = RgbImage::new((w * scale) as u32, (h * scale) as u32);
    let floor_colours: Vec<Rgb<u8>> = g
        .regions()
        .iter()
        .map(|r| floor_colour(r.kind, r.id))
        .collect();
    for j in 0..g.height() {
        for i in 0..g.width() {
            let (ii, jj) = (i as i64, j as i64);
            let region = g.region_at(ii, jj) as usize;
            let kind = g.regions().get(region).map(|r| r.kind);
            let colour = if kind == Some(RegionKind::Door) {
                DOOR
            } else if kind == Some(RegionKind::Furniture) {
                FURNITURE
            } else if !g.is_free(ii, jj) {
                WALL
            } else {
                floor_colours
                    .get(region)
                    .copied()
                    .unwrap_or(Rgb([200, 200, 200]))
            };
            let row = h - 1 - j;
            for dy in 0..scale {
                for dx in 0..scale {
                    img.put_pixel((i * scale + dx) as u32, (row * scale + dy) as u32, colour);
                }
            }
        }
    }
    let to_px = |p: &Pose| -> (f32, f32) {
        let (ox, oy) = g.origin();
        let c = g.cell_m();
        let u = (p.x - ox) / c * scale as f32;
        let v = (h * scale) as f32 - (p.y - oy) / c * scale as f32;
        (u, v)
    };
    let thickness = (scale as f32 * 0.6).max(1.0);
    for (n, trajectory) in trajectories.iter().enumerate() {
        let colour = Rgb(TRAJECTORY_COLOURS[n % TRAJECTORY_COLOURS.len()]);
        for pair in trajectory.windows(2) {
            line(
                &mut img,
                to_px(&pair[0]),
                to_px(&pair[1]),
                thickness,
                colour,
            );
        }
        if let Some(first) = trajectory.first() {
            dot(&mut img, to_px(first), (3.0 * thickness).max(3.0), colour);
            dot(
                &mut img,
                to_px(first),
                (1.5 * thickness).max(1.5),
                Rgb([255, 255, 255]),
            );
        }
    }
    img
}

/// A light floor tint: hue from the region id, lightness from the kind.
fn floor_colour(kind: RegionKind, id: u16) -> Rgb<u8> {
    let hash = u32::from(id).wrapping_mul(2_654_435_761) >> 16;
    let jitter = |shift: u32| ((hash >> shift) & 0x1f) as u8;
    match kind {
        RegionKind::Corridor => Rgb([236, 232, 222]),
        RegionKind::Washroom => Rgb([150, 200, 240]),
        RegionKind::Door => DOOR,
        RegionKind::Furniture => FURNITURE,
        RegionKind::Open => Rgb([
            200 + jitter(0) / 2,
            225 + jitter(5) / 2,
            190 + jitter(10) / 2,
        ]),
        RegionKind::Room | RegionKind::Area => {
            Rgb([200 + jitter(0), 195 + jitter(5), 190 + jitter(10)])
        }
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, colour);
    }
}

fn dot(img: &mut RgbImage, (cx, cy): (f32, f32), r: f32, colour: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if (dx * dx + dy * dy) as f32 <= r * r {
                put(img, cx as i64 + dx, cy as i64 + dy, colour);
            }
        }
    }
}

/// A thick segment: dots of radius `thickness / 2` every half pixel along it.
fn line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), thickness: f32, colour: Rgb<u8>) {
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
