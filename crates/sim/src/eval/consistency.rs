//! Consistency and diversity of the subroutines (paper, supplementary A.2): run each
//! subroutine z, held fixed, several times from the same start and heading, and compare the
//! areas the rollouts cover. Same-subroutine IoU compares two halves of one subroutine's
//! rollouts; different-subroutine IoU compares the rollouts of z_i with those of z_j. Higher
//! same than different means the subroutines are consistent and distinct (paper: 0.58 vs 0.42).
//!
//! An area is the set of [`AREA_CELL_M`] cells the track's segments pass through (sampled every
//! 5 cm), coarser than the map so that two rollouts walking the same corridor share cells.

use super::explore::{keyed_rng, BatchedAgent, ExploreError};
use crate::{Building, SimRobot};
use rand::Rng;
use serde::Serialize;
use std::collections::HashSet;
use std::sync::Arc;
use vmsr_runtime::config::Config;
use vmsr_runtime::executor::ZRule;
use vmsr_runtime::pose::Pose;

/// Side of the cells areas are measured in, metres.
pub const AREA_CELL_M: f32 = 0.25;
/// Spacing of the points sampled along each segment, metres.
const SAMPLE_M: f32 = 0.05;

/// The cells a set of tracks passes through.
pub fn covered_cells(tracks: &[&[Pose]]) -> HashSet<(i64, i64)> {
    let mut cells = HashSet::new();
    let cell = |x: f32, y: f32| {
        (
            (x / AREA_CELL_M).floor() as i64,
            (y / AREA_CELL_M).floor() as i64,
        )
    };
    for track in tracks {
        if let Some(p) = track.first() {
            cells.insert(cell(p.x, p.y));
        }
        for pair in track.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let n = (a.distance(&b) / SAMPLE_M).ceil().max(1.0) as usize;
            for s in 1..=n {
                let t = s as f32 / n as f32;
                cells.insert(cell(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)));
            }
        }
    }
    cells
}

fn as_refs(tracks: &[Vec<Pose>]) -> Vec<&[Pose]> {
    tracks.iter().map(|t| t.as_slice()).collect()
}

/// Intersection over union of two cell sets (1 for two empty sets).
pub fn iou(a: &HashSet<(i64, i64)>, b: &HashSet<(i64, i64)>) -> f64 {
    let union = a.union(b).count();
    if union == 0 {
        return 1.0;
    }
    a.intersection(b).count() as f64 / union as f64
}

/// The study's result.
#[derive(Clone, Debug, Serialize)]
pub struct ConsistencyReport {
    pub starts: usize,
    pub subroutines: usize,
    pub rollouts_per_subroutine: usize,
    pub steps: u32,
    pub area_cell_m: f32,
    /// Mean IoU between the two halves of one subroutine's rollouts.
    pub same_subroutine_iou: f64,
    /// Mean IoU between the rollouts of two different subroutines.
    pub different_subroutine_iou: f64,
    /// Per start: IoU matrix [z_i][z_j] (diagonal: same-subroutine halves).
    pub per_start: Vec<Vec<Vec<f64>>>,
}

/// Scores `tracks[start][z][rollout]`. Same-subroutine IoU compares the first and second
/// halves of one z's rollouts; different-subroutine IoU compares one half of z_i with the
/// same-sized half of z_j, so both figures compare areas of the same number of rollouts.
pub fn score(tracks: &[Vec<Vec<Vec<Pose>>>], steps: u32) -> ConsistencyReport {
    let (mut same, mut diff) = (Vec::new(), Vec::new());
    let mut per_start = Vec::new();
    let k = tracks.first().map_or(0, |t| t.len());
    let r = tracks
        .first()
        .and_then(|t| t.first())
        .map_or(0, |t| t.len());
    for per_z in tracks {
        let halves: Vec<[HashSet<(i64, i64)>; 2]> = per_z
            .iter()
            .map(|rollouts| {
                let half = rollouts.len() / 2;
                [
                    covered_cells(&as_refs(&rollouts[..half])),
                    covered_cells(&as_refs(&rollouts[half..])),
                ]
            })
            .collect();
        let mut matrix = vec![vec![0.0; halves.len()]; halves.len()];
        for i in 0..halves.len() {
            for j in 0..halves.len() {
                let v = if i == j {
                    iou(&halves[i][0], &halves[i][1])
                } else {
                    // First half of z_i against the second half of z_j, as the diagonal.
                    iou(&halves[i][0], &halves[j][1])
                };
                matrix[i][j] = v;
                if i == j {
                    same.push(v);
                } else {
                    diff.push(v);
                }
            }
        }
        per_start.push(matrix);
    }
    ConsistencyReport {
        starts: tracks.len(),
        subroutines: k,
        rollouts_per_subroutine: r,
        steps,
        area_cell_m: AREA_CELL_M,
        same_subroutine_iou: super::stats::mean(&same),
        different_subroutine_iou: super::stats::mean(&diff),
        per_start,
    }
}

/// ChaCha streams of the study (apart from the protocol's).
const STREAM_HEADING: u64 = 21;
const STREAM_POLICY: u64 = 22;

/// Runs every subroutine `rollouts` times, z fixed, for `steps` steps from each of `starts`
/// (one random heading per start, shared by all its rollouts): `tracks[start][z][rollout]`.
/// Rows go through `agent` a batch at a time.
pub fn run_study(
    agent: &mut BatchedAgent,
    building: &Arc<Building>,
    config: &Config,
    starts: &[Pose],
    rollouts: usize,
    steps: u32,
    seed: u64,
) -> Result<Vec<Vec<Vec<Vec<Pose>>>>, ExploreError> {
    let k = agent.num_subroutines();
    let keys: Vec<(usize, usize, usize)> = (0..starts.len())
        .flat_map(|s| (0..k).flat_map(move |z| (0..rollouts).map(move |r| (s, z, r))))
        .collect();
    let mut tracks = vec![vec![Vec::with_capacity(rollouts); k]; starts.len()];
    for chunk in keys.chunks(agent.batch().max(1)) {
        let mut robots: Vec<SimRobot> = chunk
            .iter()
            .map(|&(s, _, _)| {
                let mut rng = keyed_rng(seed, STREAM_HEADING, &[s as u64]);
                let heading = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                let start = Pose::new(starts[s].x, starts[s].y, heading);
                SimRobot::new(Arc::clone(building), &config.robot, start, seed)
            })
            .collect();
        let mut rngs: Vec<_> = chunk
            .iter()
            .map(|&(s, z, r)| keyed_rng(seed, STREAM_POLICY, &[s as u64, z as u64, r as u64]))
            .collect();
        let zs: Vec<usize> = chunk.iter().map(|&(_, z, _)| z).collect();
        let out = agent.run(&mut robots, &mut rngs, ZRule::Fixed(zs.clone()), steps)?;
        for (&(s, z, _), track) in chunk.iter().zip(out) {
            tracks[s][z].push(track.poses);
        }
    }
    Ok(tracks)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(y: f32, heading: f32, n: usize) -> Vec<Pose> {
        (0..=n)
            .map(|i| {
                Pose::new(
                    i as f32 * 0.4 * heading.cos(),
                    y + i as f32 * 0.4 * heading.sin(),
                    heading,
                )
            })
            .collect()
    }

    #[test]
    fn iou_of_covered_cells() {
        let a = covered_cells(&[&straight(0.1, 0.0, 5)]);
        // 2 m along x in 0.25 m cells: cells 0..=8 in one row.
        assert_eq!(a.len(), 9);
        let b = covered_cells(&[&straight(0.1, 0.0, 10)]);
        assert!((iou(&a, &b) - 9.0 / 17.0).abs() < 1e-9);
        assert_eq!(iou(&a, &a), 1.0);
    }

    #[test]
    fn same_beats_different_for_consistent_distinct_behaviours() {
        // z0 goes east, z1 goes north; rollouts of one z wobble a little.
        let start = vec![
            vec![straight(0.1, 0.0, 10), straight(0.12, 0.02, 10)],
            vec![straight(0.1, 1.5, 10), straight(0.1, 1.55, 10)],
        ];
        let report = score(&[start], 10);
        assert!(report.same_subroutine_iou > 0.5, "{report:?}");
        assert!(report.different_subroutine_iou < 0.2, "{report:?}");
        assert_eq!(report.per_start[0].len(), 2);
    }
}
