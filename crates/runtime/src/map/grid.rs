//! The occupancy grid every building is made of: 5 cm cells, each free or occupied, each
//! tagged with the region (room, corridor, door frame...) it belongs to so the renderer can
//! texture walls and floors per region.

use serde::{Deserialize, Serialize};

/// Side of one cell in metres: 5 cm (README, "The simulator").
pub const CELL_M: f32 = 0.05;

/// What kind of place a region is; the renderer and the goal tasks use it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RegionKind {
    Corridor,
    Room,
    Open,
    Washroom,
    /// The frame around a doorway: walls next to it are drawn in a distinct colour.
    Door,
    /// Free space of a loaded map, segmented at narrow passages.
    Area,
    /// One piece of furniture (occupied cells): the renderer gives it its own look.
    Furniture,
}

/// One region of a building. `id` is its index in [`OccupancyGrid::regions`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    pub id: u16,
    pub kind: RegionKind,
    pub name: String,
}

/// A 2-D occupancy grid with per-cell region ids.
///
/// Cell `(i, j)`: column `i` grows with world x, row `j` grows with world y (row 0 is the
/// *southern* edge, as in ROS maps; pictures flip it). Cell centres are at
/// `origin + (i + 0.5, j + 0.5) * cell_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    width: usize,
    height: usize,
    cell_m: f32,
    origin: (f32, f32),
    occupied: Vec<bool>,
    region: Vec<u16>,
    regions: Vec<Region>,
}

impl OccupancyGrid {
    /// A grid of `width` x `height` cells, all occupied, region 0 everywhere.
    /// `regions` must hold at least one region (region 0 is the default).
    pub fn new(
        width: usize,
        height: usize,
        cell_m: f32,
        origin: (f32, f32),
        regions: Vec<Region>,
    ) -> OccupancyGrid {
        OccupancyGrid {
            width,
            height,
            cell_m,
            origin,
            occupied: vec![true; width * height],
            region: vec![0; width * height],
            regions,
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn cell_m(&self) -> f32 {
        self.cell_m
    }
    pub fn origin(&self) -> (f32, f32) {
        self.origin
    }
    pub fn regions(&self) -> &[Region] {
        &self.regions
    }
    pub fn regions_mut(&mut self) -> &mut Vec<Region> {
        &mut self.regions
    }

    /// Linear index of a cell that is inside the grid.
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.width + i
    }

    #[inline]
    pub fn contains(&self, i: i64, j: i64) -> bool {
        i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height
    }

    /// True if the cell is free; cells outside the grid are occupied.
    #[inline]
    pub fn is_free(&self, i: i64, j: i64) -> bool {
        self.contains(i, j) && !self.occupied[self.index(i as usize, j as usize)]
    }

    /// Region id of a cell; 0 outside the grid.
    #[inline]
    pub fn region_at(&self, i: i64, j: i64) -> u16 {
        if self.contains(i, j) {
            self.region[self.index(i as usize, j as usize)]
        } else {
            0
        }
    }

    pub fn set_free(&mut self, i: usize, j: usize, free: bool) {
        let k = self.index(i, j);
        self.occupied[k] = !free;
    }

    pub fn set_region(&mut self, i: usize, j: usize, region: u16) {
        let k = self.index(i, j);
        self.region[k] = region;
    }

    /// Occupancy as a flat slice, row-major from row 0 (true = occupied).
    pub fn occupied(&self) -> &[bool] {
        &self.occupied
    }

    /// Region ids as a flat slice, row-major from row 0.
    pub fn region_ids(&self) -> &[u16] {
        &self.region
    }

    /// The cell holding a world point (may lie outside the grid).
    #[inline]
    pub fn cell_of(&self, x: f32, y: f32) -> (i64, i64) {
        (
            ((x - self.origin.0) / self.cell_m).floor() as i64,
            ((y - self.origin.1) / self.cell_m).floor() as i64,
        )
    }

    /// World coordinates of a cell's centre.
    #[inline]
    pub fn centre_of(&self, i: i64, j: i64) -> (f32, f32) {
        (
            self.origin.0 + (i as f32 + 0.5) * self.cell_m,
            self.origin.1 + (j as f32 + 0.5) * self.cell_m,
        )
    }

    /// Number of free cells.
    pub fn free_count(&self) -> usize {
        self.occupied.iter().filter(|o| !**o).count()
    }

    /// Keeps the largest 4-connected free component; the rest (unreachable rooms, slivers) become
    /// wall, so every free cell can be reached from every other. Returns its cell count.
    pub fn keep_largest_component(&mut self) -> usize {
        let free: Vec<bool> = self.occupied.iter().map(|o| !o).collect();
        let keep = largest_component(self.width, self.height, &free);
        let (w, mut size) = (self.width, 0);
        for (k, (&f, &kept)) in free.iter().zip(&keep).enumerate() {
            if kept {
                size += 1;
            } else if f {
                self.set_free(k % w, k / w, false);
            }
        }
        size
    }
}

/// The cells of the largest 4-connected component of `cells` (row-major, `width` x `height`);
/// the first found wins a tie.
pub fn largest_component(width: usize, height: usize, cells: &[bool]) -> Vec<bool> {
    let (w, h) = (width, height);
    let mut component = vec![u32::MAX; w * h];
    let mut best = (0usize, u32::MAX);
    let mut stack = Vec::new();
    let mut next = 0u32;
    for start in 0..w * h {
        if !cells[start] || component[start] != u32::MAX {
            continue;
        }
        let mut size = 0;
        component[start] = next;
        stack.push(start);
        while let Some(k) = stack.pop() {
            size += 1;
            let (i, j) = (k % w, k / w);
            let mut visit = |kk: usize| {
                if cells[kk] && component[kk] == u32::MAX {
                    component[kk] = next;
                    stack.push(kk);
                }
            };
            if i > 0 {
                visit(k - 1);
            }
            if i + 1 < w {
                visit(k + 1);
            }
            if j > 0 {
                visit(k - w);
            }
            if j + 1 < h {
                visit(k + w);
            }
        }
        if size > best.0 {
            best = (size, next);
        }
        next += 1;
    }
    component
        .iter()
        .map(|&c| c != u32::MAX && c == best.1)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_region() -> Vec<Region> {
        vec![Region {
            id: 0,
            kind: RegionKind::Room,
            name: "room".into(),
        }]
    }

    #[test]
    fn world_and_cell_coordinates_agree() {
        let g = OccupancyGrid::new(10, 5, 0.05, (-1.0, 2.0), one_region());
        let (x, y) = g.centre_of(3, 4);
        assert_eq!(g.cell_of(x, y), (3, 4));
        assert_eq!(g.cell_of(-1.0001, 2.0), (-1, 0));
    }

    #[test]
    fn outside_is_occupied() {
        let mut g = OccupancyGrid::new(4, 4, 0.05, (0.0, 0.0), one_region());
        g.set_free(1, 2, true);
        assert!(g.is_free(1, 2));
        assert!(!g.is_free(2, 1));
        assert!(!g.is_free(-1, 0));
        assert!(!g.is_free(4, 0));
        assert_eq!(g.free_count(), 1);
    }
}
