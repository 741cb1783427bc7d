//! A building: an occupancy grid with regions, and the seed its appearance is drawn from.
//! Procedural floors come from the simulator; real ones from a ROS map (`rosmap`).

use super::geodesic::clearance;
use super::grid::{OccupancyGrid, Region, RegionKind, CELL_M};
use std::collections::HashSet;

/// A floor the simulator can drive in: the grid plus the seed the renderer derives per-building
/// colours and textures from (so two buildings with the same layout still look different).
#[derive(Clone, Debug, PartialEq)]
pub struct Building {
    pub name: String,
    pub grid: OccupancyGrid,
    pub palette_seed: u64,
}

impl Building {
    pub fn new(name: impl Into<String>, grid: OccupancyGrid, palette_seed: u64) -> Building {
        Building {
            name: name.into(),
            grid,
            palette_seed,
        }
    }

    /// One walled rectangular room with `width_m` x `height_m` of free floor starting at
    /// (0.1, 0.1) (two 5 cm wall cells around it): the small known world of driver and
    /// emulator tests, where positions can be checked by hand.
    pub fn walled_room(name: impl Into<String>, width_m: f32, height_m: f32) -> Building {
        let (w, h) = (
            (width_m / CELL_M).round().max(1.0) as usize,
            (height_m / CELL_M).round().max(1.0) as usize,
        );
        let region = Region {
            id: 0,
            kind: RegionKind::Room,
            name: "room".into(),
        };
        let mut g = OccupancyGrid::new(w + 4, h + 4, CELL_M, (0.0, 0.0), vec![region]);
        for j in 2..h + 2 {
            for i in 2..w + 2 {
                g.set_free(i, j, true);
            }
        }
        Building::new(name, g, 0)
    }

    /// Every free cell, row by row from the southern edge.
    pub fn free_cells(&self) -> Vec<(i64, i64)> {
        let w = self.grid.width();
        self.grid
            .occupied()
            .iter()
            .enumerate()
            .filter(|(_, occupied)| !**occupied)
            .map(|(k, _)| ((k % w) as i64, (k / w) as i64))
            .collect()
    }

    /// A disc of radius `r` at (x, y) lies entirely in free cells: no occupied (or outside) cell
    /// comes within `r` of the centre. A disc exactly touching a wall counts as hitting it.
    pub fn disc_is_free(&self, x: f32, y: f32, r: f32) -> bool {
        if !(x.is_finite() && y.is_finite() && r.is_finite()) {
            return false;
        }
        let r = r.max(0.0);
        let g = &self.grid;
        let c = g.cell_m();
        let (ox, oy) = g.origin();
        let (i0, j0) = g.cell_of(x - r, y - r);
        let (i1, j1) = g.cell_of(x + r, y + r);
        for j in j0..=j1 {
            let y0 = oy + j as f32 * c;
            let dy = y - y.clamp(y0, y0 + c);
            for i in i0..=i1 {
                let x0 = ox + i as f32 * c;
                let dx = x - x.clamp(x0, x0 + c);
                if dx * dx + dy * dy <= r * r && !g.is_free(i, j) {
                    return false;
                }
            }
        }
        true
    }

    /// The disc of radius `r` swept from `from` to `to` stays in free cells. Sampled along the
    /// segment at most half a cell apart (both ends included), which with the disc's own extent
    /// cannot step over a wall one cell thick.
    pub fn segment_is_free(&self, from: (f32, f32), to: (f32, f32), r: f32) -> bool {
        let (dx, dy) = (to.0 - from.0, to.1 - from.1);
        let length = (dx * dx + dy * dy).sqrt();
        if !length.is_finite() {
            return false;
        }
        let samples = (length / (0.5 * self.grid.cell_m())).ceil().max(1.0) as usize;
        (0..=samples).all(|s| {
            let t = s as f32 / samples as f32;
            self.disc_is_free(from.0 + t * dx, from.1 + t * dy, r)
        })
    }

    /// The region under a world point, if the point is inside the grid.
    pub fn region_at_point(&self, x: f32, y: f32) -> Option<&Region> {
        let (i, j) = self.grid.cell_of(x, y);
        if !self.grid.contains(i, j) {
            return None;
        }
        self.grid.regions().get(self.grid.region_at(i, j) as usize)
    }

    /// Regions of one kind (e.g. the washrooms a goal task looks for).
    pub fn regions_of_kind(&self, kind: RegionKind) -> Vec<&Region> {
        self.grid
            .regions()
            .iter()
            .filter(|r| r.kind == kind)
            .collect()
    }

    /// Geodesic distance from every cell to the nearest free cell of the regions of `kind`
    /// (0 inside them): an area goal's field. `None` where the building has no such cell.
    pub fn field_to(&self, kind: RegionKind) -> Option<super::GeodesicField> {
        let ids: Vec<u16> = self.regions_of_kind(kind).iter().map(|r| r.id).collect();
        self.field_to_regions(&ids)
    }

    /// As [`Building::field_to`], to the free cells of the regions `ids`.
    pub fn field_to_regions(&self, ids: &[u16]) -> Option<super::GeodesicField> {
        let g = &self.grid;
        let w = g.width();
        let sources: Vec<(i64, i64)> = g
            .region_ids()
            .iter()
            .zip(g.occupied())
            .enumerate()
            .filter(|(_, (id, occupied))| !**occupied && ids.contains(id))
            .map(|(k, _)| ((k % w) as i64, (k / w) as i64))
            .collect();
        (!sources.is_empty()).then(|| super::GeodesicField::from_sources(g, &sources))
    }

    /// Width and height of the grid, metres.
    pub fn size_m(&self) -> (f32, f32) {
        let c = self.grid.cell_m();
        (self.grid.width() as f32 * c, self.grid.height() as f32 * c)
    }

    /// The regions that are rooms, where the paper's exploration starts are drawn: rooms,
    /// open areas and washrooms of a generated floor; of a loaded map, every area it was cut
    /// into at narrow passages except those shaped like a corridor: long and narrow, with a
    /// width (twice the largest clearance in the area: the widest circle it holds) of at most
    /// [`CORRIDOR_MAX_WIDTH_M`] and a length (the area over that width) of at least
    /// [`CORRIDOR_MIN_ELONGATION`] widths. Corridors and doorways are never rooms.
    pub fn room_regions(&self) -> HashSet<u16> {
        let g = &self.grid;
        let n = g.regions().len();
        let (mut cells, mut clear_max) = (vec![0u64; n], vec![0f32; n]);
        let has_areas = g.regions().iter().any(|r| r.kind == RegionKind::Area);
        if has_areas {
            let clear = clearance(g);
            for (k, (&occupied, &region)) in g.occupied().iter().zip(g.region_ids()).enumerate() {
                if let (false, Some(c)) = (occupied, cells.get_mut(region as usize)) {
                    *c += 1;
                    let m = &mut clear_max[region as usize];
                    *m = m.max(clear[k]);
                }
            }
        }
        let cell_area = f64::from(g.cell_m()).powi(2);
        g.regions()
            .iter()
            .filter(|r| match r.kind {
                RegionKind::Room | RegionKind::Open | RegionKind::Washroom => true,
                RegionKind::Corridor | RegionKind::Door | RegionKind::Furniture => false,
                RegionKind::Area => {
                    let k = r.id as usize;
                    let count = cells.get(k).copied().unwrap_or(0);
                    if count == 0 {
                        return false;
                    }
                    let width = 2.0 * f64::from(clear_max[k]);
                    let length = count as f64 * cell_area / width.max(1e-6);
                    let corridor = width <= f64::from(CORRIDOR_MAX_WIDTH_M)
                        && length >= f64::from(CORRIDOR_MIN_ELONGATION) * width;
                    !corridor
                }
            })
            .map(|r| r.id)
            .collect()
    }
}

/// Widest a loaded map's area may be and still count as a corridor, metres.
pub const CORRIDOR_MAX_WIDTH_M: f32 = 3.0;
/// Length over width from which a narrow area of a loaded map counts as a corridor.
pub const CORRIDOR_MIN_ELONGATION: f32 = 4.0;

#[cfg(test)]
mod tests {
    use super::*;

    /// A map-like building of `Area` regions: a 10 x 1.5 m strip and a 5 x 5 m room.
    fn strip_and_room() -> Building {
        let regions = vec![
            Region {
                id: 0,
                kind: RegionKind::Area,
                name: "strip".into(),
            },
            Region {
                id: 1,
                kind: RegionKind::Area,
                name: "room".into(),
            },
        ];
        let (w, h) = (320, 140);
        let mut g = OccupancyGrid::new(w, h, CELL_M, (0.0, 0.0), regions);
        for j in 2..32 {
            for i in 2..202 {
                g.set_free(i, j, true);
            }
        }
        for j in 40..140 - 2 {
            for i in 210..310 {
                g.set_free(i, j, true);
                g.set_region(i, j, 1);
            }
        }
        Building::new("map", g, 0)
    }

    #[test]
    fn a_long_narrow_area_is_a_corridor_and_a_square_one_a_room() {
        let rooms = strip_and_room().room_regions();
        assert_eq!(rooms, HashSet::from([1]));
        let floor = Building::walled_room("room", 4.0, 3.0);
        assert_eq!(floor.room_regions(), HashSet::from([0]));
    }
}
