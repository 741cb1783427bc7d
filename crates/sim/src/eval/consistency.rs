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
use vmsr_runtime::pose::{wrap_angle, Pose};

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
    /// The IoU matrix [z_i][z_j] (diagonal: same-subroutine halves), mean over starts.
    pub iou_matrix: Vec<Vec<f64>>,
    /// What each subroutine does, from its rollouts.
    pub per_subroutine: Vec<SubroutineStats>,
    /// Per start: IoU matrix [z_i][z_j] (diagonal: same-subroutine halves).
    pub per_start: Vec<Vec<Vec<f64>>>,
}

/// What one subroutine, held fixed, does over its rollouts (read off the pose tracks).
#[derive(Clone, Debug, Serialize)]
pub struct SubroutineStats {
    pub z: usize,
    /// Mean straight-line distance from the start to the end, metres.
    pub mean_net_displacement_m: f64,
    /// Mean signed net turn, degrees (counter-clockwise positive).
    pub mean_net_turn_deg: f64,
    /// Per step of the rollout: the fractions of [forward (moved), left, right, neither (stay
    /// or a blocked forward)].
    pub moves_by_step: Vec<[f64; 4]>,
}

/// The moves a track made, step by step: 0 forward, 1 left, 2 right, 3 neither.
fn moves(track: &[Pose]) -> impl Iterator<Item = usize> + '_ {
    track.windows(2).map(|w| {
        let turn = wrap_angle(w[1].heading - w[0].heading);
        if w[0].distance(&w[1]) > 1e-4 {
            0
        } else if turn > 1e-4 {
            1
        } else if turn < -1e-4 {
            2
        } else {
            3
        }
    })
}

/// Per-subroutine figures of `tracks[start][z][rollout]`.
pub fn subroutine_stats(tracks: &[Vec<Vec<Vec<Pose>>>]) -> Vec<SubroutineStats> {
    let k = tracks.first().map_or(0, |t| t.len());
    (0..k)
        .map(|z| {
            let all: Vec<&Vec<Pose>> = tracks.iter().flat_map(|t| &t[z]).collect();
            let n = all.len().max(1) as f64;
            let steps = all
                .iter()
                .map(|t| t.len().saturating_sub(1))
                .max()
                .unwrap_or(0);
            let mut counts = vec![[0f64; 4]; steps];
            let (mut displacement, mut turn) = (0.0, 0.0);
            for t in &all {
                if let (Some(a), Some(b)) = (t.first(), t.last()) {
                    displacement += f64::from(a.distance(b));
                }
                turn += t
                    .windows(2)
                    .map(|w| f64::from(wrap_angle(w[1].heading - w[0].heading)))
                    .sum::<f64>();
                for (step, m) in moves(t).enumerate() {
                    counts[step][m] += 1.0;
                }
            }
            for c in counts.iter_mut() {
                let total: f64 = c.iter().sum();
                if total > 0.0 {
                    c.iter_mut().for_each(|v| *v /= total);
                }
            }
            SubroutineStats {
                z,
                mean_net_displacement_m: displacement / n,
                mean_net_turn_deg: (turn / n).to_degrees(),
                moves_by_step: counts,
            }
        })
        .collect()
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
        iou_matrix: mean_matrix(&per_start, k),
        per_subroutine: subroutine_stats(tracks),
        per_start,
    }
}

/// The element-wise mean of `k x k` matrices (zeros for none).
fn mean_matrix(ms: &[Vec<Vec<f64>>], k: usize) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; k]; k];
    for m in ms {
        for (row, mrow) in out.iter_mut().zip(m) {
            for (v, x) in row.iter_mut().zip(mrow) {
                *v += x / ms.len() as f64;
            }
        }
    }
    out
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
        let out = agent.run(&mut robots, &mut rngs, ZRule::Fixed(zs), steps)?;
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
        assert_eq!(report.iou_matrix, report.per_start[0]);
        let z0 = &report.per_subroutine[0];
        assert!((z0.mean_net_displacement_m - 4.0).abs() < 0.01, "{z0:?}");
        assert_eq!(z0.moves_by_step.len(), 10);
        assert_eq!(
            z0.moves_by_step[0],
            [1.0, 0.0, 0.0, 0.0],
            "straight tracks only move"
        );
    }

    #[test]
    fn moves_and_turns_are_read_off_the_track() {
        let turn = 30f32.to_radians();
        let track = vec![
            Pose::new(0.0, 0.0, 0.0),
            Pose::new(0.0, 0.0, turn),
            Pose::new(0.0, 0.0, 2.0 * turn),
            Pose::new(0.0, 0.0, turn),
            Pose::new(0.0, 0.0, turn),
        ];
        assert_eq!(moves(&track).collect::<Vec<_>>(), vec![1, 1, 2, 3]);
        let stats = subroutine_stats(&[vec![vec![track]]]);
        assert!(
            (stats[0].mean_net_turn_deg - 30.0).abs() < 1e-3,
            "{stats:?}"
        );
        assert_eq!(stats[0].mean_net_displacement_m, 0.0);
    }
}
