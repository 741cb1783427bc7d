//! The seeded generator of office-like floors.
//!
//! The generator lays corridors on a jittered lattice (a random spanning tree of its edges plus
//! a few loops, so there are straight runs, L, T and the odd cross junction), fills the blocks
//! between corridors with rooms by binary space partition, turns a few blocks into open areas,
//! and then lets walls appear wherever two regions meet. Doors are cut through those walls: every
//! room gets one onto a corridor where it touches one, otherwise onto a neighbour that is already
//! reachable, so the whole floor is one connected free space. Everything is drawn from one
//! `ChaCha8Rng`, so a seed gives the same bytes on every machine.
//!
//! Regions, for the renderer: walls are two cells (10 cm) thick and each wall cell carries the
//! region of the side it faces, so a ray that hits a wall from a room sees that room's region.
//! Doorways (floor) and the wall cells framing them carry the one `Door` region; region 0 is a
//! corridor. Two small rooms opening off the floor are `Washroom`s.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vmsr_runtime::map::{Building, OccupancyGrid, Region, RegionKind, CELL_M};

/// Outer size of a generated floor, metres. Sizes are clamped to 10..=200 m per side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorSize {
    pub width_m: f32,
    pub height_m: f32,
}

/// Knobs of the generator, metres. Defaults give a plausible office floor.
const STRIP_M: f32 = 6.0; // depth of the room strip between the outer wall and the first corridor
const BLOCK_M: f32 = 12.0; // nominal spacing of corridor lines
const LINE_JITTER_M: f32 = 1.5;
const CORRIDOR_WIDTH_M: (f32, f32) = (1.8, 2.6);
const ROOM_MIN_SIDE_M: f32 = 2.6;
const ROOM_MAX_SIDE_M: f32 = 9.0;
const ROOM_AREA_M2: (f32, f32) = (12.0, 48.0);
const DOOR_WIDTH_M: (f32, f32) = (0.9, 1.1);
const OPENING_WIDTH_M: (f32, f32) = (2.5, 5.0);
const EXTRA_CORRIDOR_P: f64 = 0.3;
const OPEN_AREA_P: f64 = 0.12;
const SUITE_DOOR_P: f64 = 0.2;
const WASHROOM_AREA_M2: (f32, f32) = (6.0, 30.0);
/// Cells kept between a door and the corner of its wall, so jambs exist on both sides.
const DOOR_MARGIN_CELLS: usize = 6;
/// Free cells a door needs on each side, so it never opens onto a sliver.
const DOOR_DEPTH_CELLS: usize = 8;
const OUTER_WALL_CELLS: usize = 3;
const JAMB_CELLS: usize = 2;

/// A half-open rectangle of cells `[i0, i1) x [j0, j1)`.
#[derive(Clone, Copy, Debug)]
struct CellRect {
    i0: usize,
    j0: usize,
    i1: usize,
    j1: usize,
}

impl CellRect {
    fn from_metres(x0: f32, y0: f32, x1: f32, y1: f32, w: usize, h: usize) -> CellRect {
        let c = |v: f32, n: usize| ((v / CELL_M).round().max(0.0) as usize).min(n);
        CellRect {
            i0: c(x0, w),
            j0: c(y0, h),
            i1: c(x1, w),
            j1: c(y1, h),
        }
    }
    fn area_m2(&self) -> f32 {
        (self.i1.saturating_sub(self.i0) * self.j1.saturating_sub(self.j0)) as f32 * CELL_M * CELL_M
    }
}

/// Generates an office-like floor. Same `(name, seed, size)` gives the same building.
pub fn generate(name: &str, seed: u64, size: FloorSize) -> Building {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let width_m = clamp_side(size.width_m);
    let height_m = clamp_side(size.height_m);
    let w = (width_m / CELL_M).round() as usize;
    let h = (height_m / CELL_M).round() as usize;

    let xs = corridor_lines(width_m, &mut rng);
    let ys = corridor_lines(height_m, &mut rng);
    let x_widths: Vec<f32> = xs
        .iter()
        .map(|_| uniform(&mut rng, CORRIDOR_WIDTH_M))
        .collect();
    let y_widths: Vec<f32> = ys
        .iter()
        .map(|_| uniform(&mut rng, CORRIDOR_WIDTH_M))
        .collect();
    let edges = corridor_edges(xs.len(), ys.len(), &mut rng);

    // Regions: corridors first (region 0 is a corridor, the harmless default), then rooms.
    let mut regions = Vec::new();
    let mut corridor_rects = Vec::new();
    let line_region = |regions: &mut Vec<Region>, name: String| {
        let id = regions.len() as u16;
        regions.push(Region {
            id,
            kind: RegionKind::Corridor,
            name,
        });
        id
    };
    let x_regions: Vec<u16> = (0..xs.len())
        .map(|a| line_region(&mut regions, format!("corridor-ns-{a}")))
        .collect();
    let y_regions: Vec<u16> = (0..ys.len())
        .map(|b| line_region(&mut regions, format!("corridor-ew-{b}")))
        .collect();
    for e in &edges {
        let rect = match *e {
            Edge::East(a, b) => {
                let half = y_widths[b] / 2.0;
                (
                    CellRect::from_metres(
                        xs[a] - half,
                        ys[b] - half,
                        xs[a + 1] + half,
                        ys[b] + half,
                        w,
                        h,
                    ),
                    y_regions[b],
                )
            }
            Edge::North(a, b) => {
                let half = x_widths[a] / 2.0;
                (
                    CellRect::from_metres(
                        xs[a] - half,
                        ys[b] - half,
                        xs[a] + half,
                        ys[b + 1] + half,
                        w,
                        h,
                    ),
                    x_regions[a],
                )
            }
        };
        corridor_rects.push(rect);
    }
    if edges.is_empty() {
        // A single lattice node (a small floor): one corridor along the longer side.
        let (x, y) = (xs[0], ys[0]);
        let half = x_widths[0] / 2.0;
        let rect = if width_m >= height_m {
            CellRect::from_metres(
                STRIP_M / 2.0,
                y - half,
                width_m - STRIP_M / 2.0,
                y + half,
                w,
                h,
            )
        } else {
            CellRect::from_metres(
                x - half,
                STRIP_M / 2.0,
                x + half,
                height_m - STRIP_M / 2.0,
                w,
                h,
            )
        };
        corridor_rects.push((rect, y_regions[0]));
    }

    // Blocks between corridor lines, shrunk away from the corridors that run along them.
    let col_bounds: Vec<f32> = std::iter::once(0.0)
        .chain(xs.iter().copied())
        .chain([width_m])
        .collect();
    let row_bounds: Vec<f32> = std::iter::once(0.0)
        .chain(ys.iter().copied())
        .chain([height_m])
        .collect();
    let mut label = vec![0u16; w * h];
    let mut rooms: Vec<RoomInfo> = Vec::new();
    for p in 0..col_bounds.len() - 1 {
        for q in 0..row_bounds.len() - 1 {
            let has = |e: Edge| edges.contains(&e);
            // Sides of block (p, q): west line xs[p-1], east xs[p], south ys[q-1], north ys[q].
            let west = p >= 1 && q >= 1 && q < ys.len() && has(Edge::North(p - 1, q - 1));
            let east = p < xs.len() && q >= 1 && q < ys.len() && has(Edge::North(p, q - 1));
            let south = q >= 1 && p >= 1 && p < xs.len() && has(Edge::East(p - 1, q - 1));
            let north = q < ys.len() && p >= 1 && p < xs.len() && has(Edge::East(p - 1, q));
            let x0 = col_bounds[p] + if west { x_widths[p - 1] / 2.0 } else { 0.0 };
            let x1 = col_bounds[p + 1] - if east { x_widths[p] / 2.0 } else { 0.0 };
            let y0 = row_bounds[q] + if south { y_widths[q - 1] / 2.0 } else { 0.0 };
            let y1 = row_bounds[q + 1] - if north { y_widths[q] / 2.0 } else { 0.0 };
            let on_corridor = west || east || south || north;
            let leaves = if on_corridor && rng.random_bool(OPEN_AREA_P) {
                vec![(x0, y0, x1, y1, true)]
            } else {
                let mut out = Vec::new();
                split_rooms((x0, y0, x1, y1), &mut rng, &mut out);
                out.into_iter()
                    .map(|(a, b, c, d)| (a, b, c, d, false))
                    .collect()
            };
            for (a, b, c, d, open) in leaves {
                let rect = CellRect::from_metres(a, b, c, d, w, h);
                let id = regions.len() as u16;
                let number = rooms.len();
                regions.push(Region {
                    id,
                    kind: if open {
                        RegionKind::Open
                    } else {
                        RegionKind::Room
                    },
                    name: if open {
                        format!("open-{number}")
                    } else {
                        format!("room-{number}")
                    },
                });
                paint(&mut label, w, rect, id);
                rooms.push(RoomInfo {
                    region: id,
                    area_m2: rect.area_m2(),
                    open,
                });
            }
        }
    }
    for (rect, id) in &corridor_rects {
        paint(&mut label, w, *rect, *id);
    }
    let door_region = regions.len() as u16;
    regions.push(Region {
        id: door_region,
        kind: RegionKind::Door,
        name: "door frames".into(),
    });

    // Walls: wherever two wall groups meet (all corridors are one group), and the outer wall.
    let group: Vec<u16> = regions
        .iter()
        .map(|r| {
            if r.kind == RegionKind::Corridor {
                0
            } else {
                r.id
            }
        })
        .collect();
    let mut grid = OccupancyGrid::new(w, h, CELL_M, (0.0, 0.0), regions);
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            grid.set_region(i, j, label[k]);
            let border = i < OUTER_WALL_CELLS
                || j < OUTER_WALL_CELLS
                || i + OUTER_WALL_CELLS >= w
                || j + OUTER_WALL_CELLS >= h;
            let g = group[label[k] as usize];
            let meets_other = !border
                && (j - 1..=j + 1)
                    .any(|jj| (i - 1..=i + 1).any(|ii| group[label[jj * w + ii] as usize] != g));
            grid.set_free(i, j, !(border || meets_other));
        }
    }

    let mut doors = DoorCutter {
        grid: &mut grid,
        group: &group,
        door_region,
    };
    let runs = boundary_runs(&label, &group, w, h);
    connect_rooms(&mut doors, &runs, &rooms, &mut rng);
    grid.keep_largest_component();
    tag_washrooms(&mut grid, &rooms, &mut rng);
    let furnished = crate::furniture::furnish(&mut grid, seed);
    debug_assert_eq!(furnished.taken_back, 0, "furniture rule cut floor {name}");

    Building {
        name: name.to_string(),
        grid,
        palette_seed: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5A17_E11E_D00D_F00D,
    }
}

fn clamp_side(v: f32) -> f32 {
    if v.is_finite() {
        v.clamp(10.0, 200.0)
    } else {
        10.0
    }
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f32, f32)) -> f32 {
    rng.random_range(lo..hi)
}

/// Centre lines of the corridors across one extent: a room strip at each end, lines about one
/// block apart in between, each jittered.
fn corridor_lines(extent: f32, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let inner = extent - 2.0 * STRIP_M;
    let gaps = (inner / BLOCK_M).round().max(0.0) as usize;
    if gaps == 0 {
        return vec![extent / 2.0 + rng.random_range(-1.0..1.0)];
    }
    (0..=gaps)
        .map(|k| {
            let base = STRIP_M + k as f32 * inner / gaps as f32;
            let jitter = if k == 0 || k == gaps {
                1.0
            } else {
                LINE_JITTER_M
            };
            base + rng.random_range(-jitter..jitter)
        })
        .collect()
}

/// An edge of the corridor lattice: `East(a, b)` joins node (a, b) to (a + 1, b),
/// `North(a, b)` joins (a, b) to (a, b + 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Edge {
    East(usize, usize),
    North(usize, usize),
}

/// A random spanning tree of the lattice (randomised Kruskal) plus a few extra edges for loops.
fn corridor_edges(nx: usize, ny: usize, rng: &mut ChaCha8Rng) -> Vec<Edge> {
    let mut all = Vec::new();
    for b in 0..ny {
        for a in 0..nx {
            if a + 1 < nx {
                all.push(Edge::East(a, b));
            }
            if b + 1 < ny {
                all.push(Edge::North(a, b));
            }
        }
    }
    all.shuffle(rng);
    let mut sets = UnionFind::new(nx * ny);
    let node = |a: usize, b: usize| b * nx + a;
    let mut chosen = Vec::new();
    for e in all {
        let (u, v) = match e {
            Edge::East(a, b) => (node(a, b), node(a + 1, b)),
            Edge::North(a, b) => (node(a, b), node(a, b + 1)),
        };
        if sets.union(u, v) || rng.random_bool(EXTRA_CORRIDOR_P) {
            chosen.push(e);
        }
    }
    chosen
}

/// Splits a block into rooms of varied sizes (binary space partition); leaves are rooms.
fn split_rooms(r: (f32, f32, f32, f32), rng: &mut ChaCha8Rng, out: &mut Vec<(f32, f32, f32, f32)>) {
    let (x0, y0, x1, y1) = r;
    let (w, h) = (x1 - x0, y1 - y0);
    if w <= 0.0 || h <= 0.0 {
        return;
    }
    let target_area = uniform(rng, ROOM_AREA_M2);
    let small = w * h <= target_area && w <= ROOM_MAX_SIDE_M && h <= ROOM_MAX_SIDE_M;
    let split_x = w >= h;
    let length = if split_x { w } else { h };
    if small || length <= 2.0 * ROOM_MIN_SIDE_M + CELL_M {
        out.push(r);
        return;
    }
    let cut = rng.random_range(ROOM_MIN_SIDE_M..length - ROOM_MIN_SIDE_M);
    if split_x {
        split_rooms((x0, y0, x0 + cut, y1), rng, out);
        split_rooms((x0 + cut, y0, x1, y1), rng, out);
    } else {
        split_rooms((x0, y0, x1, y0 + cut), rng, out);
        split_rooms((x0, y0 + cut, x1, y1), rng, out);
    }
}

fn paint(label: &mut [u16], w: usize, r: CellRect, id: u16) {
    for j in r.j0..r.j1 {
        label[j * w + r.i0..j * w + r.i1].fill(id);
    }
}

struct RoomInfo {
    region: u16,
    area_m2: f32,
    open: bool,
}

/// A straight piece of wall between two wall groups `a < b`. `vertical`: the wall runs north
/// (boundary between columns `line - 1` and `line`, rows `start..start + len`); otherwise it
/// runs east (between rows `line - 1` and `line`, columns `start..start + len`).
#[derive(Clone, Copy, Debug)]
struct Run {
    a: u16,
    b: u16,
    vertical: bool,
    line: usize,
    start: usize,
    len: usize,
}

/// Every straight boundary between two wall groups, as maximal runs.
fn boundary_runs(label: &[u16], group: &[u16], w: usize, h: usize) -> Vec<Run> {
    let mut marks: Vec<(u16, u16, bool, usize, usize)> = Vec::new();
    for j in 0..h {
        for i in 0..w {
            let g = group[label[j * w + i] as usize];
            if i + 1 < w {
                let e = group[label[j * w + i + 1] as usize];
                if e != g {
                    marks.push((g.min(e), g.max(e), true, i + 1, j));
                }
            }
            if j + 1 < h {
                let n = group[label[(j + 1) * w + i] as usize];
                if n != g {
                    marks.push((g.min(n), g.max(n), false, j + 1, i));
                }
            }
        }
    }
    marks.sort_unstable();
    let mut runs: Vec<Run> = Vec::new();
    for (a, b, vertical, line, pos) in marks {
        if let Some(last) = runs.last_mut() {
            if last.a == a
                && last.b == b
                && last.vertical == vertical
                && last.line == line
                && last.start + last.len == pos
            {
                last.len += 1;
                continue;
            }
        }
        runs.push(Run {
            a,
            b,
            vertical,
            line,
            start: pos,
            len: 1,
        });
    }
    runs
}

/// Cuts openings through the walls the generator made.
struct DoorCutter<'a> {
    grid: &'a mut OccupancyGrid,
    group: &'a [u16],
    door_region: u16,
}

impl DoorCutter<'_> {
    /// Cell (i, j) in run coordinates: `across` counts from the boundary line (the wall is
    /// `across` -1 and 0), `along` along the run.
    fn cell(run: &Run, across: i64, along: usize) -> (i64, i64) {
        if run.vertical {
            (run.line as i64 + across, along as i64)
        } else {
            (along as i64, run.line as i64 + across)
        }
    }

    /// Cuts an opening `width` cells wide at `start` along the run if both sides have room
    /// for a robot to stand; returns whether it did.
    fn cut(&mut self, run: &Run, start: usize, width: usize) -> bool {
        let mid = start + width / 2;
        for along in [start, mid, start + width - 1] {
            for k in 0..DOOR_DEPTH_CELLS as i64 {
                let (i0, j0) = Self::cell(run, -2 - k, along);
                let (i1, j1) = Self::cell(run, 1 + k, along);
                if !self.grid.is_free(i0, j0) || !self.grid.is_free(i1, j1) {
                    return false;
                }
            }
        }
        for along in start..start + width {
            for across in [-1, 0] {
                let (i, j) = Self::cell(run, across, along);
                self.grid.set_free(i as usize, j as usize, true);
                self.grid
                    .set_region(i as usize, j as usize, self.door_region);
            }
        }
        let jambs = (start.saturating_sub(JAMB_CELLS)..start)
            .chain(start + width..start + width + JAMB_CELLS);
        for along in jambs {
            for across in [-1, 0] {
                let (i, j) = Self::cell(run, across, along);
                if self.grid.contains(i, j) && !self.grid.is_free(i, j) {
                    self.grid
                        .set_region(i as usize, j as usize, self.door_region);
                }
            }
        }
        true
    }

    /// A door of random width at a random place along the run, if the run is long enough.
    fn door(&mut self, run: &Run, rng: &mut ChaCha8Rng) -> bool {
        let width = (uniform(rng, DOOR_WIDTH_M) / CELL_M).round() as usize;
        self.opening(run, width, rng)
    }

    fn opening(&mut self, run: &Run, width: usize, rng: &mut ChaCha8Rng) -> bool {
        let Some(slack) = run.len.checked_sub(width + 2 * DOOR_MARGIN_CELLS) else {
            return false;
        };
        // Try a few places: a random one first, then spread along the run.
        let first = rng.random_range(0..=slack);
        (0..4).any(|t| {
            let offset = (first + t * slack / 4) % (slack + 1);
            self.cut(run, run.start + DOOR_MARGIN_CELLS + offset, width)
        })
    }

    fn group_of(&self, region: u16) -> u16 {
        self.group[region as usize]
    }
}

/// Gives every room a way in: a door to the corridor where it touches one, wide openings for
/// open areas, the odd door between neighbouring rooms, and doors to reachable neighbours for
/// rooms off the corridors. Rooms that cannot be reached are walled up.
fn connect_rooms(doors: &mut DoorCutter, runs: &[Run], rooms: &[RoomInfo], rng: &mut ChaCha8Rng) {
    let n = doors.group.len();
    let mut sets = UnionFind::new(n);
    let runs_of = |g: u16| -> Vec<&Run> { runs.iter().filter(|r| r.a == g || r.b == g).collect() };
    for room in rooms {
        let g = doors.group_of(room.region);
        let mine = runs_of(g);
        let mut to_corridor: Vec<&Run> = mine.iter().copied().filter(|r| r.a == 0).collect();
        to_corridor.sort_by_key(|r| std::cmp::Reverse(r.len));
        if room.open {
            for run in &to_corridor {
                let want = (uniform(rng, OPENING_WIDTH_M) / CELL_M).round() as usize;
                let width = want.min(run.len.saturating_sub(2 * DOOR_MARGIN_CELLS));
                if width * 2 >= want && doors.opening(run, width, rng) {
                    sets.union(g as usize, 0);
                }
            }
        } else if let Some(run) = to_corridor.first() {
            // The longest stretch of corridor wall gets the door, at a random place on it.
            if doors.door(run, rng) {
                sets.union(g as usize, 0);
            }
        }
        if room.area_m2 > 20.0 && rng.random_bool(SUITE_DOOR_P) {
            let neighbours: Vec<&Run> = mine.iter().copied().filter(|r| r.a != 0).collect();
            if !neighbours.is_empty() {
                let run = neighbours[rng.random_range(0..neighbours.len())];
                if doors.door(run, rng) {
                    sets.union(run.a as usize, run.b as usize);
                }
            }
        }
    }
    // Rooms off the corridors: a door to a neighbour already connected, until nothing changes.
    loop {
        let mut progress = false;
        for room in rooms {
            let g = doors.group_of(room.region) as usize;
            if sets.find(g) == sets.find(0) {
                continue;
            }
            for run in runs_of(g as u16) {
                let other = if run.a as usize == g { run.b } else { run.a } as usize;
                if sets.find(other) == sets.find(0) && doors.door(run, rng) {
                    sets.union(g, other);
                    progress = true;
                    break;
                }
            }
        }
        if !progress {
            break;
        }
    }
}

/// Tags two small rooms that open onto a corridor as washrooms (a goal task looks for them).
fn tag_washrooms(grid: &mut OccupancyGrid, rooms: &[RoomInfo], rng: &mut ChaCha8Rng) {
    let mut has_free = vec![false; grid.regions().len()];
    for (occupied, region) in grid.occupied().iter().zip(grid.region_ids()) {
        if !occupied {
            has_free[*region as usize] = true;
        }
    }
    let mut candidates: Vec<u16> = rooms
        .iter()
        .filter(|r| {
            !r.open
                && has_free[r.region as usize]
                && (WASHROOM_AREA_M2.0..=WASHROOM_AREA_M2.1).contains(&r.area_m2)
        })
        .map(|r| r.region)
        .collect();
    candidates.shuffle(rng);
    for (n, id) in candidates.into_iter().take(2).enumerate() {
        if let Some(region) = grid.regions_mut().get_mut(id as usize) {
            region.kind = RegionKind::Washroom;
            region.name = format!("washroom-{n}");
        }
    }
}

/// Disjoint sets over `0..n` (path halving, union by index).
struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> UnionFind {
        UnionFind {
            parent: (0..n).collect(),
        }
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }
    /// Joins the sets of `a` and `b`; false if they were already one. The smaller root wins,
    /// so the corridor group 0 stays its set's root.
    fn union(&mut self, a: usize, b: usize) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        self.parent[hi] = lo;
        true
    }
}
