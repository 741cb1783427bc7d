//! Furniture for the generated floors: tall pieces (cabinets, shelves, lockers, plants,
//! partitions, pillars) that the robot bumps into and the camera sees.
//!
//! Why only tall pieces: the camera sits at 1.2 m looking 15° down, so anything lower than
//! the lens leaves the picture when the robot gets close (a desk at about 0.6 m, a bin at
//! 0.9 m). An obstacle the camera cannot see teaches nothing. Every piece here is at least
//! 1.3 m tall, so it stays in view up to contact.
//!
//! Why the floor stays connected: a piece is placed only if the band of [`CLEAR_M`] around it
//! is empty floor of its own region, save the straight wall it stands against, and no doorway
//! is within [`DOOR_KEEP_M`]. Whatever path ran through the piece's footprint can then go round
//! it through that band, which is wider than the robot; [`furnish`] checks the whole floor
//! afterwards anyway and takes pieces back, newest first, until the robot can reach everywhere
//! it could before.
//!
//! Each piece is its own region (kind [`RegionKind::Furniture`], named `<piece>-<n>`), so the
//! renderer gives it its own colours and height. Furniture is drawn from its own random stream,
//! so a seed's walls, rooms and doors are the same with or without it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vmsr_runtime::map::geodesic::clearance;
use vmsr_runtime::map::grid::largest_component;
use vmsr_runtime::map::{OccupancyGrid, Region, RegionKind};

/// Empty floor kept all round a piece (but for the wall behind it), metres: over twice the
/// robot's 0.18 m radius, so the robot can always pass between a piece and anything else.
pub const CLEAR_M: f32 = 0.75;
/// No piece within this distance of a doorway, metres.
pub const DOOR_KEEP_M: f32 = 1.0;
/// Radius of the robot whose reachability [`furnish`] preserves, metres.
const ROBOT_RADIUS_M: f32 = 0.18;
/// Pieces tried per square metre of room floor, and per metre of corridor wall.
const ROOM_DENSITY_PER_M2: f32 = 0.12;
const CORRIDOR_DENSITY_PER_M: f32 = 0.1;
/// Placement attempts per wanted piece before giving up on it.
const ATTEMPTS: usize = 12;

/// What a piece of furniture is. Its name prefixes its region's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Piece {
    Cabinet,
    Shelf,
    Locker,
    Plant,
    Partition,
    Pillar,
}

impl Piece {
    pub const ALL: [Piece; 6] = [
        Piece::Cabinet,
        Piece::Shelf,
        Piece::Locker,
        Piece::Plant,
        Piece::Partition,
        Piece::Pillar,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Piece::Cabinet => "cabinet",
            Piece::Shelf => "shelf",
            Piece::Locker => "locker",
            Piece::Plant => "plant",
            Piece::Partition => "partition",
            Piece::Pillar => "pillar",
        }
    }

    /// The piece a furniture region's name (`shelf-3`) says it is.
    pub fn from_region_name(name: &str) -> Option<Piece> {
        let prefix = name.split('-').next()?;
        Piece::ALL.into_iter().find(|p| p.name() == prefix)
    }

    /// Footprint ranges, metres: width along the wall it backs onto, depth away from it.
    /// Pillars stand free; partitions jut out of a wall, so their depth is their length.
    fn size_m(self) -> ((f32, f32), (f32, f32)) {
        match self {
            Piece::Cabinet => ((0.8, 1.2), (0.45, 0.6)),
            Piece::Shelf => ((0.8, 1.8), (0.3, 0.4)),
            Piece::Locker => ((0.9, 1.5), (0.45, 0.5)),
            Piece::Plant => ((0.4, 0.6), (0.4, 0.6)),
            Piece::Partition => ((0.1, 0.1), (1.2, 2.0)),
            Piece::Pillar => ((0.4, 0.7), (0.4, 0.7)),
        }
    }

    /// Standing against a wall (true) or free in the floor (false).
    fn against_wall(self) -> bool {
        !matches!(self, Piece::Pillar)
    }
}

/// Which pieces go where, with their weights.
fn menu(kind: RegionKind) -> &'static [(Piece, u32)] {
    match kind {
        RegionKind::Corridor => &[(Piece::Cabinet, 2), (Piece::Plant, 2), (Piece::Locker, 1)],
        RegionKind::Washroom => &[(Piece::Cabinet, 1), (Piece::Plant, 1)],
        RegionKind::Open => &[
            (Piece::Pillar, 3),
            (Piece::Partition, 2),
            (Piece::Plant, 2),
            (Piece::Shelf, 2),
            (Piece::Cabinet, 1),
        ],
        _ => &[
            (Piece::Cabinet, 3),
            (Piece::Shelf, 3),
            (Piece::Locker, 1),
            (Piece::Plant, 2),
            (Piece::Partition, 1),
        ],
    }
}

/// A footprint in cells, `[i0, i1) x [j0, j1)`, and the side (if any) it backs onto.
#[derive(Clone, Copy, Debug)]
struct Footprint {
    i0: i64,
    j0: i64,
    i1: i64,
    j1: i64,
    /// Unit step from the piece towards the wall behind it.
    back: Option<(i64, i64)>,
}

/// What [`furnish`] did: pieces standing, and pieces the safety net took back (none, if the
/// placement rule holds; the tests check it does).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Furnished {
    pub pieces: usize,
    pub taken_back: usize,
}

/// Adds furniture to a generated floor (see the module notes).
pub fn furnish(grid: &mut OccupancyGrid, seed: u64) -> Furnished {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xF0_2417_07E5_EED5);
    let cell = grid.cell_m();
    let clear = (CLEAR_M / cell).ceil() as i64;
    let near_door = near_doors(grid, (DOOR_KEEP_M / cell).ceil() as i64);
    let (_, reach_before) = reachable(grid);

    // Candidate cells per region: free, off the doorways' keep-out.
    let regions: Vec<Region> = grid.regions().to_vec();
    let mut cells: Vec<Vec<(i64, i64)>> = vec![Vec::new(); regions.len()];
    for j in 0..grid.height() as i64 {
        for i in 0..grid.width() as i64 {
            let k = grid.index(i as usize, j as usize);
            if grid.is_free(i, j) && !near_door[k] {
                cells[grid.region_at(i, j) as usize].push((i, j));
            }
        }
    }
    let mut placed: Vec<(Footprint, u16)> = Vec::new();
    for region in &regions {
        let wanted = match region.kind {
            RegionKind::Room | RegionKind::Open | RegionKind::Washroom => {
                cells[region.id as usize].len() as f32 * cell * cell * ROOM_DENSITY_PER_M2
            }
            // Corridors are about 2 m wide: area / 2 m is the length, times two walls.
            RegionKind::Corridor => {
                cells[region.id as usize].len() as f32 * cell * cell * CORRIDOR_DENSITY_PER_M
            }
            _ => 0.0,
        };
        let candidates = &cells[region.id as usize];
        if candidates.is_empty() {
            continue;
        }
        // Fractional counts become a whole number of pieces by chance, on average right.
        let n = wanted.floor() as usize + usize::from(rng.random::<f32>() < wanted.fract());
        let menu = menu(region.kind);
        let total: u32 = menu.iter().map(|(_, w)| w).sum();
        for _ in 0..n {
            let mut pick = rng.random_range(0..total);
            let piece = menu
                .iter()
                .find(|(_, w)| {
                    let hit = pick < *w;
                    pick = pick.saturating_sub(*w);
                    hit
                })
                .map(|(p, _)| *p)
                .unwrap_or(Piece::Cabinet);
            for _ in 0..ATTEMPTS {
                let at = candidates[rng.random_range(0..candidates.len())];
                if let Some(fp) = try_place(grid, &near_door, piece, at, region.id, clear, &mut rng)
                {
                    let id = grid.regions().len() as u16;
                    let name = format!("{}-{}", piece.name(), placed.len());
                    grid.regions_mut().push(Region {
                        id,
                        kind: RegionKind::Furniture,
                        name,
                    });
                    paint(grid, &fp, id, false);
                    placed.push((fp, region.id));
                    break;
                }
            }
        }
    }
    // The safety net: take pieces back, newest first, while any cell the robot could reach
    // before is out of reach now.
    let mut taken_back = 0;
    while !placed.is_empty() && !covers(&reachable(grid), &reach_before) {
        if let Some((fp, floor)) = placed.pop() {
            paint(grid, &fp, floor, true);
            taken_back += 1;
        }
    }
    Furnished {
        pieces: placed.len(),
        taken_back,
    }
}

/// Tries to put `piece` at `at` (a free cell of `region`): against the nearest straight wall
/// if it stands against one, centred on `at` otherwise. Checks the footprint and its band.
fn try_place(
    grid: &OccupancyGrid,
    near_door: &[bool],
    piece: Piece,
    at: (i64, i64),
    region: u16,
    clear: i64,
    rng: &mut ChaCha8Rng,
) -> Option<Footprint> {
    let cell = grid.cell_m();
    let ((w0, w1), (d0, d1)) = piece.size_m();
    let width = ((rng.random_range(w0..=w1) / cell).round() as i64).max(1);
    let depth = ((rng.random_range(d0..=d1) / cell).round() as i64).max(1);
    let fp = if piece.against_wall() {
        // The nearest wall straight up, down, left or right, within a metre.
        let reach = (1.0 / cell) as i64;
        let (dist, back) = [(1, 0), (-1, 0), (0, 1), (0, -1)]
            .into_iter()
            .filter_map(|(di, dj)| {
                (0..reach)
                    .find(|s| !grid.is_free(at.0 + di * (s + 1), at.1 + dj * (s + 1)))
                    .map(|s| (s, (di, dj)))
            })
            .min_by_key(|(s, _)| *s)?;
        // The piece's back row is the free cell next to the wall.
        let (bi, bj) = (at.0 + back.0 * dist, at.1 + back.1 * dist);
        let half = width / 2;
        let (i0, j0, i1, j1) = match back {
            (1, 0) => (bi - depth + 1, bj - half, bi + 1, bj - half + width),
            (-1, 0) => (bi, bj - half, bi + depth, bj - half + width),
            (0, 1) => (bi - half, bj - depth + 1, bi - half + width, bj + 1),
            _ => (bi - half, bj, bi - half + width, bj + depth),
        };
        Footprint {
            i0,
            j0,
            i1,
            j1,
            back: Some(back),
        }
    } else {
        Footprint {
            i0: at.0 - width / 2,
            j0: at.1 - depth / 2,
            i1: at.0 - width / 2 + width,
            j1: at.1 - depth / 2 + depth,
            back: None,
        }
    };
    // The footprint: free cells of this region, away from doors.
    for j in fp.j0..fp.j1 {
        for i in fp.i0..fp.i1 {
            if !grid.is_free(i, j)
                || grid.region_at(i, j) != region
                || near_door[grid.index(i as usize, j as usize)]
            {
                return None;
            }
        }
    }
    // The wall behind: every cell directly behind the back row is occupied (a straight wall).
    if let Some((di, dj)) = fp.back {
        let behind: Vec<(i64, i64)> = match (di, dj) {
            (1, 0) => (fp.j0..fp.j1).map(|j| (fp.i1, j)).collect(),
            (-1, 0) => (fp.j0..fp.j1).map(|j| (fp.i0 - 1, j)).collect(),
            (0, 1) => (fp.i0..fp.i1).map(|i| (i, fp.j1)).collect(),
            _ => (fp.i0..fp.i1).map(|i| (i, fp.j0 - 1)).collect(),
        };
        if behind.iter().any(|&(i, j)| grid.is_free(i, j)) {
            return None;
        }
    }
    // The band: free floor of this region all round, except on the wall's side.
    let (mut bi0, mut bj0, mut bi1, mut bj1) =
        (fp.i0 - clear, fp.j0 - clear, fp.i1 + clear, fp.j1 + clear);
    match fp.back {
        Some((1, 0)) => bi1 = fp.i1,
        Some((-1, 0)) => bi0 = fp.i0,
        Some((0, 1)) => bj1 = fp.j1,
        Some(_) => bj0 = fp.j0,
        None => {}
    }
    for j in bj0..bj1 {
        for i in bi0..bi1 {
            let inside = i >= fp.i0 && i < fp.i1 && j >= fp.j0 && j < fp.j1;
            if !inside && (!grid.is_free(i, j) || grid.region_at(i, j) != region) {
                return None;
            }
        }
    }
    Some(fp)
}

/// Marks a footprint occupied with region `id`, or (`free`) gives it back to the floor `id`.
fn paint(grid: &mut OccupancyGrid, fp: &Footprint, id: u16, free: bool) {
    for j in fp.j0..fp.j1 {
        for i in fp.i0..fp.i1 {
            grid.set_free(i as usize, j as usize, free);
            grid.set_region(i as usize, j as usize, id);
        }
    }
}

/// Cells within `keep` (chessboard) of a doorway's floor.
fn near_doors(grid: &OccupancyGrid, keep: i64) -> Vec<bool> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let door: Vec<bool> = grid
        .regions()
        .iter()
        .map(|r| r.kind == RegionKind::Door)
        .collect();
    let mut out = vec![false; (w * h) as usize];
    // Separable dilation: rows, then columns.
    let mut rows = vec![false; (w * h) as usize];
    for j in 0..h {
        let mut last = i64::MIN / 2;
        for i in 0..w {
            let r = grid.region_at(i, j) as usize;
            if grid.is_free(i, j) && door.get(r).copied().unwrap_or(false) {
                last = i;
            }
            if i - last <= keep {
                rows[(j * w + i) as usize] = true;
            }
        }
        let mut next = i64::MAX / 2;
        for i in (0..w).rev() {
            let r = grid.region_at(i, j) as usize;
            if grid.is_free(i, j) && door.get(r).copied().unwrap_or(false) {
                next = i;
            }
            if next - i <= keep {
                rows[(j * w + i) as usize] = true;
            }
        }
    }
    for i in 0..w {
        let mut last = i64::MIN / 2;
        for j in 0..h {
            if rows[(j * w + i) as usize] {
                last = j;
            }
            if j - last <= keep {
                out[(j * w + i) as usize] = true;
            }
        }
        let mut next = i64::MAX / 2;
        for j in (0..h).rev() {
            if rows[(j * w + i) as usize] {
                next = j;
            }
            if next - j <= keep {
                out[(j * w + i) as usize] = true;
            }
        }
    }
    out
}

/// The cells the robot's centre can reach from the largest connected part of the floor the
/// robot fits in (4-connected over cells at least its radius from anything occupied).
/// Returns (fits, reachable) per cell.
pub fn reachable(grid: &OccupancyGrid) -> (Vec<bool>, Vec<bool>) {
    let fits: Vec<bool> = clearance(grid)
        .iter()
        .map(|&c| c >= ROBOT_RADIUS_M)
        .collect();
    let reach = largest_component(grid.width(), grid.height(), &fits);
    (fits, reach)
}

/// True if every cell reachable `before` that the robot still fits in is reachable `after`:
/// cells next to a new piece are lost by design, nothing beyond them may be cut off.
fn covers(after: &(Vec<bool>, Vec<bool>), before: &[bool]) -> bool {
    let (fits, reach) = after;
    before
        .iter()
        .zip(fits.iter().zip(reach))
        .all(|(&b, (&f, &r))| !b || !f || r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::building::generate;
    use crate::FloorSize;

    fn bare_and_furnished(seed: u64, size: (f32, f32)) -> (OccupancyGrid, OccupancyGrid, usize) {
        let furnished = generate(
            "t",
            seed,
            FloorSize {
                width_m: size.0,
                height_m: size.1,
            },
        )
        .grid;
        // The same floor with its furniture taken out.
        let mut bare = furnished.clone();
        let pieces = furnished
            .regions()
            .iter()
            .filter(|r| r.kind == RegionKind::Furniture)
            .count();
        for j in 0..bare.height() {
            for i in 0..bare.width() {
                let r = bare.region_at(i as i64, j as i64) as usize;
                if furnished.regions()[r].kind == RegionKind::Furniture {
                    bare.set_free(i, j, true);
                }
            }
        }
        (bare, furnished, pieces)
    }

    #[test]
    fn furniture_keeps_every_region_and_every_reachable_cell_reachable() {
        let mut total = 0;
        for seed in 0..12u64 {
            let size = (
                20.0 + 7.0 * (seed % 5) as f32,
                18.0 + 9.0 * (seed % 3) as f32,
            );
            let (bare, furnished, pieces) = bare_and_furnished(seed, size);
            total += pieces;
            let (_, before) = reachable(&bare);
            let after = reachable(&furnished);
            assert!(
                covers(&after, &before),
                "seed {seed}: a piece cut the floor"
            );
            // Every region the robot could enter before, it can enter now.
            let regions_of = |reach: &[bool]| {
                let mut seen = vec![false; furnished.regions().len()];
                for (k, &r) in reach.iter().enumerate() {
                    if r {
                        seen[furnished.region_ids()[k] as usize] = true;
                    }
                }
                seen
            };
            let (was, is) = (regions_of(&before), regions_of(&after.1));
            for (id, (a, b)) in was.iter().zip(&is).enumerate() {
                let piece = furnished.regions()[id].kind == RegionKind::Furniture;
                assert!(
                    piece || !a || *b,
                    "seed {seed}: region {id} became unreachable"
                );
            }
            // No piece stands in a doorway's keep-out.
            let near = near_doors(&bare, (DOOR_KEEP_M / bare.cell_m()).ceil() as i64);
            for (k, &r) in furnished.region_ids().iter().enumerate() {
                if furnished.regions()[r as usize].kind == RegionKind::Furniture {
                    assert!(!near[k], "seed {seed}: furniture next to a door");
                }
            }
        }
        assert!(total > 100, "only {total} pieces on 12 floors");
    }

    #[test]
    fn the_same_seed_gives_the_same_furniture_and_the_walls_do_not_move() {
        let (bare, a, _) = bare_and_furnished(3, (30.0, 24.0));
        let (_, b, _) = bare_and_furnished(3, (30.0, 24.0));
        assert_eq!(a, b);
        // Taking the pieces out leaves exactly the unfurnished plan's walls.
        let mut plain = a.clone();
        let extra = plain.regions().len()
            - plain
                .regions()
                .iter()
                .filter(|r| r.kind == RegionKind::Furniture)
                .count();
        plain.regions_mut().truncate(extra);
        assert_eq!(bare.occupied().len(), plain.occupied().len());
        assert!(
            a.occupied().iter().filter(|o| **o).count()
                > bare.occupied().iter().filter(|o| **o).count()
        );
    }

    #[test]
    fn the_placement_rule_alone_keeps_the_floor_connected() {
        for seed in 20..40u64 {
            let mut grid = generate(
                "t",
                seed,
                FloorSize {
                    width_m: 30.0,
                    height_m: 30.0,
                },
            )
            .grid;
            // Furnish again on top (denser than ever generated): still nothing taken back.
            let again = furnish(&mut grid, seed + 1000);
            assert_eq!(again.taken_back, 0, "seed {seed}");
        }
    }

    #[test]
    fn piece_names_round_trip() {
        for p in Piece::ALL {
            assert_eq!(
                Piece::from_region_name(&format!("{}-12", p.name())),
                Some(p)
            );
        }
        assert_eq!(Piece::from_region_name("room-3"), None);
    }
}
