//! Geodesic distance fields over free space: the shortest path length, in metres, from a set of
//! source cells to every free cell, moving between 8-connected cell centres.
//!
//! Straight moves cost one cell, diagonal moves √2 cells, and a diagonal move is allowed only
//! when both cells it cuts past are free (no squeezing between two wall cells that touch at a
//! corner). The distances are exact shortest paths on that graph (Dijkstra), which is what the
//! tests check on hand-made maps; they over-estimate Euclidean lengths by at most ~8 %.

use super::grid::OccupancyGrid;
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

/// Weighted searches repeated on one grid with one cost map (a planner choosing goal after
/// goal): the same values as [`GeodesicField::from_sources_weighted_within`], bit for bit, from
/// a bucket queue instead of a binary heap, with every buffer kept between searches and only
/// the cells a search touched reset before the next one.
///
/// Exact because a bucket spans half the cheapest step: nothing still queued can improve a cell
/// of the bucket being emptied, so its cells are final in any order, and each one's value is
/// the minimum of the same candidates (neighbour's final value plus step times cost).
pub struct WeightedSearch {
    field: GeodesicField,
    /// Per cell, bit `b` set if the move `NEIGHBOURS[b]` is allowed from it (free cell to free
    /// cell, diagonals only past two free cells); 0 on occupied cells.
    moves: Vec<u8>,
    free: Vec<bool>,
    cost: Vec<f32>,
    /// Width of one bucket in cost units, and the ring of buckets (cell indices).
    bucket: f32,
    ring: Vec<Vec<u32>>,
    done: Vec<bool>,
    /// Cells given a finite value by the last search, and those it settled, in order.
    touched: Vec<u32>,
    settled: Vec<u32>,
}

impl WeightedSearch {
    /// Entering a cell costs its step length times `cost[cell]` (row-major like the grid; a
    /// cost of the wrong length, or not finite and positive everywhere, counts as 1 everywhere).
    pub fn new(grid: &OccupancyGrid, cost: &[f32]) -> WeightedSearch {
        let (w, h) = (grid.width(), grid.height());
        let c = grid.cell_m();
        let cost = if cost.len() == w * h && cost.iter().all(|v| v.is_finite() && *v > 0.0) {
            cost.to_vec()
        } else {
            vec![1.0; w * h]
        };
        let (low, high) = cost
            .iter()
            .fold((f32::INFINITY, 0f32), |(l, h), &v| (l.min(v), h.max(v)));
        let (low, high) = if low.is_finite() {
            (low, high)
        } else {
            (1.0, 1.0)
        };
        // Half the cheapest step: a step always lands at least one bucket further on.
        let bucket = 0.5 * c * low;
        let widest = c * std::f32::consts::SQRT_2 * high;
        let slots = ((widest / bucket).ceil() as usize + 4).next_power_of_two();
        let moves = (0..w * h)
            .map(|k| {
                let (i, j) = ((k % w) as i64, (k / w) as i64);
                if !grid.is_free(i, j) {
                    return 0;
                }
                let mut mask = 0u8;
                for (b, (di, dj)) in NEIGHBOURS.iter().enumerate() {
                    let open = grid.is_free(i + di, j + dj)
                        && (*di == 0
                            || *dj == 0
                            || (grid.is_free(i + di, j) && grid.is_free(i, j + dj)));
                    mask |= u8::from(open) << b;
                }
                mask
            })
            .collect();
        WeightedSearch {
            field: GeodesicField {
                width: w,
                height: h,
                cell_m: c,
                origin: grid.origin(),
                values: vec![f32::INFINITY; w * h],
            },
            moves,
            free: grid.occupied().iter().map(|o| !o).collect(),
            cost,
            bucket,
            ring: vec![Vec::new(); slots],
            done: vec![false; w * h],
            touched: Vec::new(),
            settled: Vec::new(),
        }
    }

    /// The field of the last search.
    pub fn field(&self) -> &GeodesicField {
        &self.field
    }

    /// The cells (row-major indices) the last search settled with a finite value, in the order
    /// it settled them (cheapest first, ties in no particular order).
    pub fn settled(&self) -> &[u32] {
        &self.settled
    }

    /// Costs from the nearest of `sources` up to `limit` (costlier cells are infinite), as
    /// [`GeodesicField::from_sources_weighted_within`] gives them. With a `target`, the search
    /// stops once the target is settled: its value and those of every cell cheaper than it
    /// along the way are then exact, and cells not yet settled are infinite, so following
    /// [`GeodesicField::downhill`] from the target gives a shortest path to a source.
    pub fn run(
        &mut self,
        sources: &[(i64, i64)],
        limit: f32,
        target: Option<(i64, i64)>,
    ) -> &GeodesicField {
        let (w, h) = (self.field.width, self.field.height);
        // As the reference: a limit that is not a number cuts nothing.
        let limit = if limit.is_nan() { f32::INFINITY } else { limit };
        for &k in &self.touched {
            self.field.values[k as usize] = f32::INFINITY;
            self.done[k as usize] = false;
        }
        self.touched.clear();
        self.settled.clear();
        for slot in &mut self.ring {
            slot.clear();
        }
        let per_bucket = 1.0 / self.bucket;
        // The ring's length is a power of two.
        let wrap = self.ring.len() - 1;
        let slot_of = |d: f32| (d * per_bucket) as usize;
        let values = &mut self.field.values;
        let mut queued = 0usize;
        for &(i, j) in sources {
            if i >= 0 && j >= 0 && (i as usize) < w && (j as usize) < h {
                let k = j as usize * w + i as usize;
                if self.free[k] && values[k] != 0.0 {
                    values[k] = 0.0;
                    self.touched.push(k as u32);
                    self.ring[0].push(k as u32);
                    queued += 1;
                }
            }
        }
        let target = target
            .filter(|&(i, j)| i >= 0 && j >= 0 && (i as usize) < w && (j as usize) < h)
            .map(|(i, j)| j as usize * w + i as usize);
        let last = if limit < 0.0 { 0 } else { slot_of(limit) };
        let c = self.field.cell_m;
        let diagonal = c * std::f32::consts::SQRT_2;
        let sw = w as isize;
        // NEIGHBOURS as (row-major offset, step length).
        let steps: [(isize, f32); 8] = [
            (1, c),
            (-1, c),
            (sw, c),
            (-sw, c),
            (sw + 1, diagonal),
            (-sw + 1, diagonal),
            (sw - 1, diagonal),
            (-sw - 1, diagonal),
        ];
        let mut current = 0usize;
        'search: while queued > 0 && current <= last {
            let slot = current & wrap;
            while let Some(k) = self.ring[slot].pop() {
                queued -= 1;
                let k = k as usize;
                let d = values[k];
                // A stale entry: settled already, or moved to a cheaper bucket since.
                if self.done[k] || slot_of(d) != current {
                    continue;
                }
                self.done[k] = true;
                if d > limit {
                    continue;
                }
                self.settled.push(k as u32);
                if target == Some(k) {
                    break 'search;
                }
                let mask = self.moves[k];
                for (b, &(du, step)) in steps.iter().enumerate() {
                    if mask & (1 << b) == 0 {
                        continue;
                    }
                    let nk = (k as isize + du) as usize;
                    let nd = d + step * self.cost[nk];
                    if nd < values[nk] {
                        if values[nk] == f32::INFINITY {
                            self.touched.push(nk as u32);
                        }
                        values[nk] = nd;
                        self.ring[slot_of(nd) & wrap].push(nk as u32);
                        queued += 1;
                    }
                }
            }
            current += 1;
        }
        // Only settled cells within the limit keep their values.
        for &k in &self.touched {
            let k = k as usize;
            if !self.done[k] || values[k] > limit {
                values[k] = f32::INFINITY;
            }
        }
        &self.field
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
///
/// Each pass takes a row at a time: first what the row before offers (independent per cell),
/// then the run along the row. Each cell ends up with the minimum of the same candidates as a
/// cell-by-cell pass, so the values are the same to the bit.
pub fn clearance(grid: &OccupancyGrid) -> Vec<f32> {
    let (w, h) = (grid.width(), grid.height());
    let c = grid.cell_m();
    let diagonal = c * std::f32::consts::SQRT_2;
    let occupied = grid.occupied();
    let mut d = vec![0f32; w * h];
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if !occupied[k] {
                // Beyond the edge is occupied: at most half a cell past the border cell.
                let edge = i.min(j).min(w - 1 - i).min(h - 1 - j);
                d[k] = (edge as f32 + 1.0) * c;
            }
        }
    }
    // The row `from` offers each cell of `row` itself plus one cell, its neighbours plus √2.
    let offer = |row: &mut [f32], from: &[f32]| {
        let n = row.len();
        row[0] = row[0].min(from[0] + c);
        if n > 1 {
            row[0] = row[0].min(from[1] + diagonal);
            row[n - 1] = row[n - 1].min(from[n - 1] + c).min(from[n - 2] + diagonal);
        }
        for i in 1..n.saturating_sub(1) {
            row[i] = row[i]
                .min(from[i] + c)
                .min(from[i - 1] + diagonal)
                .min(from[i + 1] + diagonal);
        }
    };
    for j in 0..h {
        let (before, row) = d.split_at_mut(j * w);
        let row = &mut row[..w];
        if j > 0 {
            offer(row, &before[(j - 1) * w..]);
        }
        for i in 1..w {
            row[i] = row[i].min(row[i - 1] + c);
        }
    }
    for j in (0..h).rev() {
        let (row, after) = d[j * w..].split_at_mut(w);
        if j + 1 < h {
            offer(row, &after[..w]);
        }
        for i in (0..w.saturating_sub(1)).rev() {
            row[i] = row[i].min(row[i + 1] + c);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::grid::{Region, RegionKind};
    use rand::{Rng, SeedableRng};

    /// The cell-by-cell chamfer transform that [`clearance`] reorganised.
    fn clearance_reference(grid: &OccupancyGrid) -> Vec<f32> {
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

    #[test]
    fn clearance_agrees_with_the_cell_by_cell_transform_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (w, h) in [(1, 1), (1, 7), (9, 1), (2, 2), (37, 23), (64, 50)] {
            let region = Region {
                id: 0,
                kind: RegionKind::Room,
                name: "r".into(),
            };
            let mut g = OccupancyGrid::new(w, h, 0.05, (0.0, 0.0), vec![region]);
            for j in 0..h {
                for i in 0..w {
                    g.set_free(i, j, rng.random::<f64>() >= 0.15);
                }
            }
            let fast = clearance(&g);
            let reference = clearance_reference(&g);
            assert_eq!(fast.len(), reference.len());
            for (k, (a, b)) in fast.iter().zip(&reference).enumerate() {
                assert!(a.to_bits() == b.to_bits(), "{w}x{h} cell {k}: {a} vs {b}");
            }
        }
    }
}
