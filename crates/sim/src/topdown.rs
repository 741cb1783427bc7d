//! Top-down pictures of a building with trajectories drawn on it, for people to look at.
//!
//! North is up (grid row 0, the southern edge, is the picture's bottom row). Walls are dark,
//! floors are tinted by region kind and id so rooms are told apart, door frames are orange,
//! washrooms blue. Each trajectory is a coloured polyline with a dot at its start.

use image::{Rgb, RgbImage};
use vmsr_runtime::draw::{dot, line, palette};
use vmsr_runtime::map::grid::RegionKind;
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;

/// Pictures are scaled up by a whole factor until their longer side reaches this many pixels.
const MIN_LONG_SIDE_PX: usize = 600;

const WALL: Rgb<u8> = Rgb([40, 40, 46]);
const DOOR: Rgb<u8> = Rgb([230, 140, 40]);
const FURNITURE: Rgb<u8> = Rgb([150, 105, 70]);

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
        let colour = palette(n);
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
