//! Pictures of the evaluation: per-method coverage (every rollout overlaid on the top-down map,
//! paper Fig. A5) and the affordance model's entropy at sampled poses (Fig. A3: a bigger, warmer
//! disc where α is less sure which subroutine to run, e.g. at junctions and doors).

use super::explore::{keyed_rng, BatchedAgent, ExploreError};
use crate::{topdown, Building};
use image::{Rgb, RgbImage};
use rand::Rng;
use serde::Serialize;
use std::collections::HashSet;
use vmsr_runtime::map::RegionKind;
use vmsr_runtime::pose::Pose;

/// Top-down coverage of one method: all its tracks, each in its own colour.
pub fn coverage(building: &Building, tracks: &[&[Pose]]) -> RgbImage {
    topdown::draw(building, tracks)
}

/// Entropy of α's softmax, normalised by ln K (0: one subroutine certain, 1: uniform), at
/// poses on a lattice `spacing_m` apart where the robot fits, each with a seeded random
/// heading. Returns (pose, normalised entropy) pairs.
pub fn affordance_entropy(
    agent: &mut BatchedAgent,
    building: &Building,
    radius_m: f32,
    spacing_m: f32,
    seed: u64,
) -> Result<Vec<(Pose, f32)>, ExploreError> {
    let g = &building.grid;
    let step = ((spacing_m / g.cell_m()).round() as usize).max(1);
    let mut rng = keyed_rng(seed, 31, &[]);
    let mut poses = Vec::new();
    for j in (step / 2..g.height()).step_by(step) {
        for i in (step / 2..g.width()).step_by(step) {
            let (x, y) = g.centre_of(i as i64, j as i64);
            if building.disc_is_free(x, y, radius_m) {
                let heading = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                poses.push(Pose::new(x, y, heading));
            }
        }
    }
    let k = agent.num_subroutines();
    let norm = if k > 1 { (k as f32).ln() } else { 1.0 };
    let mut out = Vec::with_capacity(poses.len());
    for chunk in poses.chunks(agent.batch().max(1)) {
        let probs = agent.affordance_probs(chunk)?;
        for (pose, p) in chunk.iter().zip(probs.chunks(k)) {
            let h: f32 = p.iter().filter(|&&q| q > 0.0).map(|&q| -q * q.ln()).sum();
            out.push((*pose, (h / norm).clamp(0.0, 1.0)));
        }
    }
    Ok(out)
}

/// The entropy samples drawn on the map: disc radius and colour (blue → red) grow with entropy,
/// stretched over the range the samples span (a near-uniform α would otherwise paint every
/// disc the same); [`entropy_range`] gives that range for the caption.
pub fn entropy_map(building: &Building, samples: &[(Pose, f32)], spacing_m: f32) -> RgbImage {
    let mut img = topdown::draw(building, &[]);
    let (lo, hi) = entropy_range(samples);
    let span = (hi - lo).max(1e-6);
    let g = &building.grid;
    let scale = img.width() as f32 / g.width().max(1) as f32;
    let max_r = 0.4 * spacing_m / g.cell_m() * scale;
    for (pose, entropy) in samples {
        let e = ((entropy - lo) / span).clamp(0.0, 1.0);
        let (ox, oy) = g.origin();
        let u = (pose.x - ox) / g.cell_m() * scale;
        let v = img.height() as f32 - (pose.y - oy) / g.cell_m() * scale;
        let r = (max_r * (0.25 + 0.75 * e)).max(1.0);
        let colour = Rgb([
            (255.0 * e) as u8,
            (60.0 + 80.0 * (1.0 - (2.0 * e - 1.0).abs())) as u8,
            (255.0 * (1.0 - e)) as u8,
        ]);
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f32 <= r * r {
                    let (x, y) = (u as i64 + dx, v as i64 + dy);
                    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
                        img.put_pixel(x as u32, y as u32, colour);
                    }
                }
            }
        }
    }
    img
}

/// The smallest and largest normalised entropy among `samples` ((0, 1) for none).
pub fn entropy_range(samples: &[(Pose, f32)]) -> (f32, f32) {
    if samples.is_empty() {
        return (0.0, 1.0);
    }
    samples
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (_, e)| {
            (lo.min(*e), hi.max(*e))
        })
}

/// α's mean normalised entropy over the samples of one class of place.
#[derive(Clone, Debug, Serialize)]
pub struct RegionEntropy {
    /// `corridor`, `junction`, `door` or `room`.
    pub class: &'static str,
    pub samples: usize,
    pub mean: f64,
}

/// Free run a junction needs in at least three of the four axis directions, metres.
const JUNCTION_ARM_M: f32 = 2.0;

/// The class of place at (x, y): `door` (a doorway), `room` ([`Building::room_regions`]),
/// `junction` (corridor with a free run of [`JUNCTION_ARM_M`] in three or four of the axis
/// directions; the generator does not label junctions) or `corridor`.
pub fn place_class(building: &Building, rooms: &HashSet<u16>, x: f32, y: f32) -> &'static str {
    let g = &building.grid;
    let (i, j) = g.cell_of(x, y);
    let region = g.region_at(i, j);
    if g.regions().get(region as usize).map(|r| r.kind) == Some(RegionKind::Door) {
        return "door";
    }
    if rooms.contains(&region) {
        return "room";
    }
    let arms = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
        .iter()
        .filter(|(dx, dy)| {
            let to = (x + dx * JUNCTION_ARM_M, y + dy * JUNCTION_ARM_M);
            building.segment_is_free((x, y), to, 0.1)
        })
        .count();
    if arms >= 3 {
        "junction"
    } else {
        "corridor"
    }
}

/// α's entropy by class of place, in the order corridor, junction, door, room (classes with
/// no sample left out).
pub fn entropy_by_place(building: &Building, samples: &[(Pose, f32)]) -> Vec<RegionEntropy> {
    let rooms = building.room_regions();
    let classes = ["corridor", "junction", "door", "room"];
    let mut sums = [(0usize, 0f64); 4];
    for (pose, entropy) in samples {
        let class = place_class(building, &rooms, pose.x, pose.y);
        if let Some(c) = classes.iter().position(|&k| k == class) {
            sums[c].0 += 1;
            sums[c].1 += f64::from(*entropy);
        }
    }
    classes
        .iter()
        .zip(sums)
        .filter(|(_, (n, _))| *n > 0)
        .map(|(&class, (n, sum))| RegionEntropy {
            class,
            samples: n,
            mean: sum / n as f64,
        })
        .collect()
}
