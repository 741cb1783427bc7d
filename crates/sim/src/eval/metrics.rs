//! Exploration metrics (paper Table 1): ADT, maximum geodesic distance from the start, and the
//! collision rate, computed from an episode's pose track on the building's occupancy grid.

use crate::{GeodesicField, OccupancyGrid};
use serde::{Deserialize, Serialize};
use vmsr_runtime::pose::Pose;

/// The figures for one episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExplorationMetrics {
    pub steps: u32,
    pub forwards: u32,
    /// Forward steps that collided.
    pub collisions: u32,
    /// Colliding forwards / forwards (0 with no forwards); lower is better.
    pub collision_rate: f32,
    /// Of `collisions`, those straight after a collision: the same forward into the same
    /// obstacle, the view unchanged (what a policy that cannot tell it was blocked does).
    #[serde(default)]
    pub repeat_collisions: u32,
    /// Largest geodesic distance from the start reached, metres; higher is better.
    pub max_geodesic_m: f32,
    /// Mean geodesic distance from every free cell to the nearest visited cell, metres; lower
    /// is better. Only cells reachable from the start count (others no robot could cover).
    pub adt_m: f32,
}

impl ExplorationMetrics {
    /// Metrics of an episode whose track is `poses` (start first), `repeats` of its
    /// `collisions` straight after a collision. Uses the fast [`GeodesicSolver`]; the free
    /// functions below are the reference it is tested against.
    pub fn compute(
        grid: &OccupancyGrid,
        poses: &[Pose],
        steps: u32,
        forwards: u32,
        collisions: u32,
        repeats: u32,
    ) -> ExplorationMetrics {
        let mut solver = GeodesicSolver::new(grid);
        ExplorationMetrics {
            steps,
            forwards,
            collisions,
            collision_rate: collision_rate(forwards, collisions),
            repeat_collisions: repeats,
            max_geodesic_m: solver.max_geodesic_from_start(poses),
            adt_m: solver.average_distance_to_trajectory(poses),
        }
    }
}

/// Colliding forwards over forwards; 0 when the robot never tried to move forward.
pub fn collision_rate(forwards: u32, collisions: u32) -> f32 {
    if forwards == 0 {
        0.0
    } else {
        collisions as f32 / forwards as f32
    }
}

/// The distinct grid cells the track passed through (pose positions), in first-visit order.
pub fn visited_cells(grid: &OccupancyGrid, poses: &[Pose]) -> Vec<(i64, i64)> {
    let mut seen = std::collections::HashSet::new();
    poses
        .iter()
        .map(|p| grid.cell_of(p.x, p.y))
        .filter(|c| seen.insert(*c))
        .collect()
}

/// Largest geodesic distance from the first pose to any later pose, metres (0 for no track).
pub fn max_geodesic_from_start(grid: &OccupancyGrid, poses: &[Pose]) -> f32 {
    let Some(start) = poses.first() else {
        return 0.0;
    };
    let field = GeodesicField::from_sources(grid, &[grid.cell_of(start.x, start.y)]);
    poses
        .iter()
        .map(|p| field.distance_at(p.x, p.y))
        .filter(|d| d.is_finite())
        .fold(0.0, f32::max)
}

/// ADT: mean geodesic distance from each free cell reachable from the track to the nearest
/// visited cell, metres (0 for no track).
pub fn average_distance_to_trajectory(grid: &OccupancyGrid, poses: &[Pose]) -> f32 {
    let visited = visited_cells(grid, poses);
    if visited.is_empty() {
        return 0.0;
    }
    let field = GeodesicField::from_sources(grid, &visited);
    mean_finite(field.values())
}

/// Mean of the finite distances (unreachable cells are infinite), in f64; 0 if there are none.
fn mean_finite(values: &[f32]) -> f32 {
    let (sum, count) = values
        .iter()
        .filter(|d| d.is_finite())
        .fold((0.0f64, 0usize), |(s, n), &d| (s + d as f64, n + 1));
    if count == 0 {
        0.0
    } else {
        (sum / count as f64) as f32
    }
}

/// Exact geodesic distance fields for the evaluation, fast enough to score thousands of
/// episodes on a 40 x 60 m floor.
///
/// The graph is [`GeodesicField`]'s (8-connected cell centres, straight steps of one cell,
/// diagonal steps of √2 cells only past two free cells), and so are the values, bit for bit:
/// each cell gets `min over neighbours of (distance + step)` in f32. With only two step lengths
/// Dijkstra needs no heap: cells reached by a straight step enter one FIFO and cells reached by
/// a diagonal step another, each in non-decreasing order of distance, so popping the smaller
/// of the two fronts is Dijkstra's order in O(cells). The grid is padded with one occupied
/// border so the inner loop has no bounds checks, and buffers are reused between fields.
#[derive(Clone, Debug)]
pub struct GeodesicSolver {
    width: usize,
    height: usize,
    /// Padded width (`width + 2`).
    stride: usize,
    cell_m: f32,
    origin: (f32, f32),
    /// Padded free mask.
    free: Vec<bool>,
    /// Padded distances of the last solve.
    values: Vec<f32>,
    sources: Vec<u32>,
    straight: std::collections::VecDeque<(f32, u32)>,
    diagonal: std::collections::VecDeque<(f32, u32)>,
}

impl GeodesicSolver {
    pub fn new(grid: &OccupancyGrid) -> GeodesicSolver {
        let (w, h) = (grid.width(), grid.height());
        let stride = w + 2;
        let mut free = vec![false; stride * (h + 2)];
        for j in 0..h {
            for i in 0..w {
                free[(j + 1) * stride + i + 1] = grid.is_free(i as i64, j as i64);
            }
        }
        GeodesicSolver {
            width: w,
            height: h,
            stride,
            cell_m: grid.cell_m(),
            origin: grid.origin(),
            values: vec![f32::INFINITY; free.len()],
            free,
            sources: Vec::new(),
            straight: Default::default(),
            diagonal: Default::default(),
        }
    }

    /// Padded index of the cell holding a world point, if it is a free cell.
    fn free_index_at(&self, x: f32, y: f32) -> Option<u32> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let i = ((x - self.origin.0) / self.cell_m).floor() as i64;
        let j = ((y - self.origin.1) / self.cell_m).floor() as i64;
        if i < 0 || j < 0 || i as usize >= self.width || j as usize >= self.height {
            return None;
        }
        let k = (j as usize + 1) * self.stride + i as usize + 1;
        self.free[k].then_some(k as u32)
    }

    /// Solves from the free cells under `poses`' positions; returns how many sources there were.
    fn solve_from_poses(&mut self, poses: &[Pose]) -> usize {
        let mut sources = std::mem::take(&mut self.sources);
        sources.clear();
        sources.extend(poses.iter().filter_map(|p| self.free_index_at(p.x, p.y)));
        self.solve(&sources);
        let n = sources.len();
        self.sources = sources;
        n
    }

    /// Fills `values` with distances from `sources` (padded indices of free cells).
    fn solve(&mut self, sources: &[u32]) {
        self.values.fill(f32::INFINITY);
        self.straight.clear();
        self.diagonal.clear();
        for &k in sources {
            if self.values[k as usize] != 0.0 {
                self.values[k as usize] = 0.0;
                self.straight.push_back((0.0, k));
            }
        }
        let s = self.stride as isize;
        let c = self.cell_m;
        let d2 = c * std::f32::consts::SQRT_2;
        let straight_steps = [1isize, -1, s, -s];
        // (diagonal offset, the two straight offsets it cuts past)
        let diagonal_steps = [
            (s + 1, 1isize, s),
            (-s + 1, 1, -s),
            (s - 1, -1, s),
            (-s - 1, -1, -s),
        ];
        let free = &self.free;
        let values = &mut self.values;
        loop {
            let take_straight = match (self.straight.front(), self.diagonal.front()) {
                (Some(a), Some(b)) => a.0 <= b.0,
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (None, None) => break,
            };
            let popped = if take_straight {
                self.straight.pop_front()
            } else {
                self.diagonal.pop_front()
            };
            let Some((d, k)) = popped else { break };
            let k = k as isize;
            if d > values[k as usize] {
                continue;
            }
            for off in straight_steps {
                let nk = (k + off) as usize;
                let nd = d + c;
                if free[nk] && nd < values[nk] {
                    values[nk] = nd;
                    self.straight.push_back((nd, nk as u32));
                }
            }
            for (off, a, b) in diagonal_steps {
                let nk = (k + off) as usize;
                let nd = d + d2;
                if free[nk] && nd < values[nk] && free[(k + a) as usize] && free[(k + b) as usize] {
                    values[nk] = nd;
                    self.diagonal.push_back((nd, nk as u32));
                }
            }
        }
    }

    /// Largest geodesic distance from the first pose to any pose, metres (0 for no track).
    /// Equal to [`max_geodesic_from_start`].
    pub fn max_geodesic_from_start(&mut self, poses: &[Pose]) -> f32 {
        let Some(start) = poses.first() else {
            return 0.0;
        };
        if self.solve_from_poses(std::slice::from_ref(start)) == 0 {
            return 0.0;
        }
        self.max_over(poses)
    }

    /// Largest finite distance, from the last solve, at any of `poses`.
    fn max_over(&self, poses: &[Pose]) -> f32 {
        poses
            .iter()
            .filter_map(|p| self.free_index_at(p.x, p.y))
            .map(|k| self.values[k as usize])
            .filter(|d| d.is_finite())
            .fold(0.0, f32::max)
    }

    /// Solves from the start once, for many tracks from that start ([`Self::max_at`]).
    pub fn start_field(&mut self, start: &Pose) -> StartField {
        self.solve_from_poses(std::slice::from_ref(start));
        StartField {
            values: self.values.clone(),
        }
    }

    /// Largest distance in `field` at any of `poses` (0 if none is reachable).
    pub fn max_at(&self, field: &StartField, poses: &[Pose]) -> f32 {
        poses
            .iter()
            .filter_map(|p| self.free_index_at(p.x, p.y))
            .filter_map(|k| field.values.get(k as usize).copied())
            .filter(|d| d.is_finite())
            .fold(0.0, f32::max)
    }

    /// ADT of a track, metres; equal to [`average_distance_to_trajectory`].
    pub fn average_distance_to_trajectory(&mut self, poses: &[Pose]) -> f32 {
        if self.solve_from_poses(poses) == 0 {
            return 0.0;
        }
        mean_finite(&self.values)
    }

    /// The metrics of one episode (as [`ExplorationMetrics::compute`]); `start` is
    /// [`Self::start_field`] of its first pose.
    pub fn metrics(
        &mut self,
        start: &StartField,
        poses: &[Pose],
        steps: u32,
        forwards: u32,
        collisions: u32,
        repeats: u32,
    ) -> ExplorationMetrics {
        ExplorationMetrics {
            steps,
            forwards,
            collisions,
            collision_rate: collision_rate(forwards, collisions),
            repeat_collisions: repeats,
            max_geodesic_m: self.max_at(start, poses),
            adt_m: self.average_distance_to_trajectory(poses),
        }
    }

    /// Distances of the last solve, unpadded, row-major like the grid (for tests and pictures).
    pub fn values(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.width * self.height);
        for j in 0..self.height {
            let row = (j + 1) * self.stride + 1;
            out.extend_from_slice(&self.values[row..row + self.width]);
        }
        out
    }

    /// Distances from arbitrary source cells (occupied or outside ones are ignored).
    pub fn solve_cells(&mut self, cells: &[(i64, i64)]) -> Vec<f32> {
        let sources: Vec<u32> = cells
            .iter()
            .filter(|&&(i, j)| {
                i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height
            })
            .map(|&(i, j)| ((j as usize + 1) * self.stride + i as usize + 1) as u32)
            .filter(|&k| self.free[k as usize])
            .collect();
        self.solve(&sources);
        self.values()
    }
}

/// A solved field from one start, shared by every track from that start.
#[derive(Clone, Debug)]
pub struct StartField {
    values: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Region, RegionKind};

    /// A 1-cell-high corridor of 10 free cells, 1 m per cell, origin (0, 0).
    fn corridor() -> OccupancyGrid {
        let region = Region {
            id: 0,
            kind: RegionKind::Corridor,
            name: "c".into(),
        };
        let mut g = OccupancyGrid::new(10, 1, 1.0, (0.0, 0.0), vec![region]);
        for i in 0..10 {
            g.set_free(i, 0, true);
        }
        g
    }

    #[test]
    fn metrics_on_a_corridor() {
        let g = corridor();
        let track = [
            Pose::new(0.5, 0.5, 0.0),
            Pose::new(2.5, 0.5, 0.0),
            Pose::new(1.5, 0.5, 0.0),
        ];
        assert!((max_geodesic_from_start(&g, &track) - 2.0).abs() < 1e-5);
        // Cells 0..=2 visited: distances 0,0,0,1,2,...,7 → mean 28/10.
        assert!((average_distance_to_trajectory(&g, &track) - 2.8).abs() < 1e-5);
        assert_eq!(collision_rate(0, 0), 0.0);
        assert!((collision_rate(8, 2) - 0.25).abs() < 1e-6);
        let m = ExplorationMetrics::compute(&g, &track, 2, 2, 0, 0);
        let mut solver = GeodesicSolver::new(&g);
        let start = solver.start_field(&track[0]);
        assert_eq!(solver.metrics(&start, &track, 2, 2, 0, 0), m);
        assert_eq!(m.collision_rate, 0.0);
        assert_eq!(max_geodesic_from_start(&g, &[]), 0.0);
    }

    /// A seeded random map: walls with the given density, some diagonal-only gaps.
    fn random_grid(seed: u64, w: usize, h: usize, density: f64) -> OccupancyGrid {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let region = Region {
            id: 0,
            kind: RegionKind::Room,
            name: "r".into(),
        };
        let mut g = OccupancyGrid::new(w, h, 0.05, (-1.0, 2.0), vec![region]);
        for j in 0..h {
            for i in 0..w {
                g.set_free(i, j, rng.random::<f64>() >= density);
            }
        }
        g
    }

    #[test]
    fn solver_agrees_with_geodesic_field_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        for seed in 0..12u64 {
            let g = random_grid(seed, 23 + seed as usize, 17, 0.1 + 0.04 * seed as f64);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + seed);
            let sources: Vec<(i64, i64)> = (0..1 + seed % 4)
                .map(|_| (rng.random_range(-1..25), rng.random_range(-1..18)))
                .collect();
            let reference = GeodesicField::from_sources(&g, &sources);
            let mut solver = GeodesicSolver::new(&g);
            let fast = solver.solve_cells(&sources);
            assert_eq!(fast.len(), reference.values().len());
            for (k, (a, b)) in fast.iter().zip(reference.values()).enumerate() {
                assert!(
                    a.to_bits() == b.to_bits(),
                    "seed {seed} cell {k}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn solver_metrics_match_the_reference_on_random_tracks() {
        use rand::{Rng, SeedableRng};
        let g = random_grid(7, 40, 30, 0.15);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut solver = GeodesicSolver::new(&g);
        for _ in 0..5 {
            let track: Vec<Pose> = (0..20)
                .map(|_| Pose::new(rng.random_range(-1.0..1.0), rng.random_range(2.0..3.5), 0.0))
                .collect();
            let adt = solver.average_distance_to_trajectory(&track);
            assert_eq!(adt, average_distance_to_trajectory(&g, &track));
            let max = solver.max_geodesic_from_start(&track);
            assert_eq!(max, max_geodesic_from_start(&g, &track));
            let field = solver.start_field(&track[0]);
            assert_eq!(solver.max_at(&field, &track), max);
        }
    }
}
