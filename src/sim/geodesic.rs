//! Geodesic distance fields over free space: the shortest path length, in metres, from a set of
//! source cells to every free cell, moving between 8-connected cell centres.
//!
//! Straight moves cost one cell, diagonal moves √2 cells, and a diagonal move is allowed only
//! when both cells it cuts past are free (no squeezing between two wall cells that touch at a
//! corner). The distances are exact shortest paths on that graph (Dijkstra), which is what the
//! tests check on hand-made maps; they over-estimate Euclidean lengths by at most ~8 %.

use crate::sim::grid::OccupancyGrid;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Distances from a set of sources; `f32::INFINITY` on occupied and unreachable cells.
#[derive(Clone, Debug, PartialEq)]
pub struct GeodesicField {
    width: usize,
    height: usize,
    cell_m: f32,
    origin: (f32, f32),
    values: Vec<f32>,
}

impl GeodesicField {
    /// Distance from the nearest of `sources` (occupied or outside sources are ignored).
    pub fn from_sources(grid: &OccupancyGrid, sources: &[(i64, i64)]) -> GeodesicField {
        Self::dijkstra(grid, sources, None, f32::INFINITY)
    }

    /// As [`from_sources`](Self::from_sources), but entering a cell costs its step length times
    /// `cost[cell]` (≥ 1, row-major like the grid): planners use it to keep away from walls.
    /// Values are then path costs, not lengths. A `cost` of the wrong length is ignored.
    pub fn from_sources_weighted(
        grid: &OccupancyGrid,
        sources: &[(i64, i64)],
        cost: &[f32],
    ) -> GeodesicField {
        Self::from_sources_weighted_within(grid, sources, cost, f32::INFINITY)
    }

    /// As [`from_sources_weighted`](Self::from_sources_weighted), but the search stops at cost
    /// `limit`: cells costlier than that are infinite. Much faster when only the neighbourhood
    /// of the sources matters (an expert picking its next goal).
    pub fn from_sources_weighted_within(
        grid: &OccupancyGrid,
        sources: &[(i64, i64)],
        cost: &[f32],
        limit: f32,
    ) -> GeodesicField {
        let cost = (cost.len() == grid.width() * grid.height()).then_some(cost);
        Self::dijkstra(grid, sources, cost, limit)
    }

    fn dijkstra(
        grid: &OccupancyGrid,
        sources: &[(i64, i64)],
        cost: Option<&[f32]>,
        limit: f32,
    ) -> GeodesicField {
        let (w, h) = (grid.width(), grid.height());
        let c = grid.cell_m();
        let occupied = grid.occupied();
        let mut values = vec![f32::INFINITY; w * h];
        // Non-negative f32s order like their bit patterns, so the heap holds plain integers.
        let mut heap: BinaryHeap<Reverse<(u32, u32)>> = BinaryHeap::new();
        for &(i, j) in sources {
            if grid.is_free(i, j) {
                let k = grid.index(i as usize, j as usize);
                if values[k] != 0.0 {
                    values[k] = 0.0;
                    heap.push(Reverse((0f32.to_bits(), k as u32)));
                }
            }
        }
        let diagonal = c * std::f32::consts::SQRT_2;
        while let Some(Reverse((bits, k))) = heap.pop() {
            let d = f32::from_bits(bits);
            let k = k as usize;
            if d > values[k] {
                continue;
            }
            if d > limit {
                // Forget what was only tentatively reached, so every finite value is exact.
                values[k] = f32::INFINITY;
                for Reverse((_, kk)) in heap.drain() {
                    if values[kk as usize] > limit {
                        values[kk as usize] = f32::INFINITY;
                    }
                }
                break;
            }
            let (i, j) = ((k % w) as i64, (k / w) as i64);
            let free = |ii: i64, jj: i64| {
                ii >= 0
                    && jj >= 0
                    && (ii as usize) < w
                    && (jj as usize) < h
                    && !occupied[jj as usize * w + ii as usize]
            };
            for (di, dj) in NEIGHBOURS {
                let (ni, nj) = (i + di, j + dj);
                if !free(ni, nj) {
                    continue;
                }
                let step = if di != 0 && dj != 0 {
                    if !free(i + di, j) || !free(i, j + dj) {
                        continue;
                    }
                    diagonal
                } else {
                    c
                };
                let nk = nj as usize * w + ni as usize;
                let nd = d + step * cost.map_or(1.0, |cost| cost[nk]);
                if nd < values[nk] {
                    values[nk] = nd;
                    heap.push(Reverse((nd.to_bits(), nk as u32)));
                }
            }
        }
        GeodesicField {
            width: w,
            height: h,
            cell_m: c,
            origin: grid.origin(),
            values,
        }
    }

    /// Distance at cell (i, j); infinite outside the grid.
    pub fn distance(&self, i: i64, j: i64) -> f32 {
        if i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height {
            self.values[j as usize * self.width + i as usize]
        } else {
            f32::INFINITY
        }
    }

    /// Distance at the cell holding world point (x, y).
    pub fn distance_at(&self, x: f32, y: f32) -> f32 {
        if !(x.is_finite() && y.is_finite()) {
            return f32::INFINITY;
        }
        let i = ((x - self.origin.0) / self.cell_m).floor() as i64;
        let j = ((y - self.origin.1) / self.cell_m).floor() as i64;
        self.distance(i, j)
    }

    /// Row-major from row 0, like the grid.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// The largest finite distance and a cell holding it (`None` if nothing is reachable).
    pub fn farthest(&self) -> Option<((i64, i64), f32)> {
        self.values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, v)| (((k % self.width) as i64, (k / self.width) as i64), *v))
    }

    /// The neighbour of (i, j) one step downhill (towards the sources), if there is one.
    /// Following it from any reachable cell arrives at a source.
    pub fn downhill(&self, i: i64, j: i64) -> Option<(i64, i64)> {
        let here = self.distance(i, j);
        if !here.is_finite() {
            return None;
        }
        NEIGHBOURS
            .iter()
            .map(|(di, dj)| (i + di, j + dj))
            .filter(|&(ni, nj)| {
                // The same diagonal rule as the search, so the path stays in free space.
                let diagonal = ni != i && nj != j;
                !diagonal || (self.distance(ni, j).is_finite() && self.distance(i, nj).is_finite())
            })
            .map(|(ni, nj)| ((ni, nj), self.distance(ni, nj)))
            .filter(|(_, d)| *d < here)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(cell, _)| cell)
    }
}

const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Distance in metres from each cell centre to the nearest occupied cell centre (0 on occupied
/// cells; the grid's outside counts as occupied), by a two-pass 3x3 chamfer transform.
pub fn clearance(grid: &OccupancyGrid) -> Vec<f32> {
    let (w, h) = (grid.width(), grid.height());
    let c = grid.cell_m();
    let diagonal = c * std::f32::consts::SQRT_2;
    let occupied = grid.occupied();
    let mut d: Vec<f32> = (0..w * h)
        .map(|k| {
            let (i, j) = (k % w, k / w);
            if occupied[k] {
                0.0
            } else {
                // Beyond the edge is occupied: at most half a cell past the border cell.
                let edge = i.min(j).min(w - 1 - i).min(h - 1 - j);
                (edge as f32 + 1.0) * c
            }
        })
        .collect();
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let mut v = d[k];
            if i > 0 {
                v = v.min(d[k - 1] + c);
            }
            if j > 0 {
                v = v.min(d[k - w] + c);
                if i > 0 {
                    v = v.min(d[k - w - 1] + diagonal);
                }
                if i + 1 < w {
                    v = v.min(d[k - w + 1] + diagonal);
                }
            }
            d[k] = v;
        }
    }
    for j in (0..h).rev() {
        for i in (0..w).rev() {
            let k = j * w + i;
            let mut v = d[k];
            if i + 1 < w {
                v = v.min(d[k + 1] + c);
            }
            if j + 1 < h {
                v = v.min(d[k + w] + c);
                if i + 1 < w {
                    v = v.min(d[k + w + 1] + diagonal);
                }
                if i > 0 {
                    v = v.min(d[k + w - 1] + diagonal);
                }
            }
            d[k] = v;
        }
    }
    d
}
