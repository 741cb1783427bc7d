//! Generated buildings and splits: determinism, size, rooms, washrooms, one connected free
//! space a robot can reach every room of, and the top-down picture.

use vmsr_runtime::map::geodesic::clearance;
use vmsr_runtime::Pose;
use vmsr_sim::building::{generate, FloorSize};
use vmsr_sim::{splits, topdown, Building, GeodesicField, OccupancyGrid, RegionKind};

/// FNV-1a over occupancy and region ids: a fingerprint of a building's bytes.
fn fingerprint(g: &OccupancyGrid) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (o, r) in g.occupied().iter().zip(g.region_ids()) {
        for b in [u8::from(*o), (*r & 0xff) as u8, (*r >> 8) as u8] {
            h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// Free cells with room for a robot disc of `radius` (centre at least radius + a cell from
/// any occupied centre), as a grid.
fn inflated(g: &OccupancyGrid, radius: f32) -> OccupancyGrid {
    let room = clearance(g);
    let mut out = g.clone();
    for (k, r) in room.iter().enumerate() {
        if *r < radius + g.cell_m() {
            out.set_free(k % g.width(), k / g.width(), false);
        }
    }
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_building() {
    let size = FloorSize {
        width_m: 24.0,
        height_m: 30.0,
    };
    let a = generate("a", 3, size);
    assert_eq!(a, generate("a", 3, size));
    let b = generate("a", 4, size);
    assert_ne!(fingerprint(&a.grid), fingerprint(&b.grid));
    assert_ne!(a.palette_seed, b.palette_seed);
}

const TEST_FINGERPRINT: u64 = 0xe392_0bf6_aa8e_ea9b;

#[test]
fn test_building_is_an_office_floor_a_robot_can_cover() {
    let b = splits::building("test").unwrap();
    // Pinned so "same name, same building on every machine" is checked; update this only when
    // the generator is changed on purpose (and say so: every dataset changes with it).
    assert_eq!(
        fingerprint(&b.grid),
        TEST_FINGERPRINT,
        "the `test` building changed"
    );
    let (w, h) = b.size_m();
    assert!(
        (w - 40.0).abs() < 0.1 && (h - 60.0).abs() < 0.1,
        "{w} x {h}"
    );
    let count = |k: RegionKind| b.regions_of_kind(k).len();
    assert!(count(RegionKind::Room) + count(RegionKind::Washroom) >= 20);
    assert_eq!(count(RegionKind::Washroom), 2);
    assert!(count(RegionKind::Corridor) >= 2 && count(RegionKind::Door) == 1);
    assert!(count(RegionKind::Open) >= 1, "a few open areas");
    assert!(
        b.grid.free_count() as f32 * 0.0025 > 0.5 * w * h,
        "mostly floor, not wall"
    );

    // Every room with floor can be reached by a robot of radius 0.18 m from one place.
    let free = b.free_cells();
    let reach = inflated(&b.grid, 0.18);
    let start = free
        .iter()
        .copied()
        .find(|&(i, j)| reach.is_free(i, j))
        .unwrap();
    let field = GeodesicField::from_sources(&reach, &[start]);
    let mut has_floor = vec![false; b.grid.regions().len()];
    let mut reached = vec![false; b.grid.regions().len()];
    for &(i, j) in &free {
        let r = b.grid.region_at(i, j) as usize;
        has_floor[r] = true;
        reached[r] |= field.distance(i, j).is_finite();
    }
    for region in b.grid.regions() {
        let id = region.id as usize;
        if has_floor[id] {
            assert!(
                reached[id],
                "{} ({:?}) cannot be reached by the robot",
                region.name, region.kind
            );
        }
    }
    // One free space: nothing free is cut off (4-connected).
    let all = GeodesicField::from_sources(&b.grid, &[free[0]]);
    assert!(free.iter().all(|&(i, j)| all.distance(i, j).is_finite()));
    let far = all.farthest().unwrap().1;
    assert!(far > 40.0, "the far end of the floor is {far} m away");
}

#[test]
fn walls_and_door_frames_carry_regions() {
    let b = generate(
        "walls",
        8,
        FloorSize {
            width_m: 30.0,
            height_m: 30.0,
        },
    );
    let g = &b.grid;
    let door = b.regions_of_kind(RegionKind::Door)[0].id;
    let mut door_walls = 0;
    let mut door_floor = 0;
    for j in 0..g.height() as i64 {
        for i in 0..g.width() as i64 {
            if g.region_at(i, j) == door {
                if g.is_free(i, j) {
                    door_floor += 1;
                } else {
                    door_walls += 1;
                }
            }
        }
    }
    assert!(
        door_floor > 0 && door_walls > 0,
        "doorways and their frames are marked"
    );
    assert!(g
        .region_ids()
        .iter()
        .all(|r| (*r as usize) < g.regions().len()));
    for (k, r) in g.regions().iter().enumerate() {
        assert_eq!(r.id as usize, k);
    }
}

#[test]
fn small_and_odd_sizes_still_make_a_floor() {
    for (w, h) in [(10.0, 10.0), (12.0, 45.0), (5.0, f32::NAN)] {
        let b = generate(
            "odd",
            1,
            FloorSize {
                width_m: w,
                height_m: h,
            },
        );
        assert!(b.grid.free_count() > 1000, "{w} x {h}");
    }
}

#[test]
fn disc_checks_are_exact_at_walls() {
    let b = generate(
        "disc",
        2,
        FloorSize {
            width_m: 10.0,
            height_m: 10.0,
        },
    );
    // The outer wall is three cells (0.15 m): a disc must stay off it entirely.
    assert!(!b.disc_is_free(0.2, 5.0, 0.1));
    assert!(!b.disc_is_free(f32::NAN, 5.0, 0.1));
    assert!(
        !b.disc_is_free(-3.0, 5.0, 0.1),
        "outside the grid is occupied"
    );
}

#[test]
fn top_down_picture_is_north_up_with_trajectories() {
    let b = generate(
        "picture",
        5,
        FloorSize {
            width_m: 20.0,
            height_m: 10.0,
        },
    );
    let free = b.free_cells();
    // The northern-most free cell.
    let &(i, j) = free.iter().max_by_key(|c| c.1).unwrap();
    let (x, y) = b.grid.centre_of(i, j);
    let path = [Pose::new(x, y, 0.0), Pose::new(x, y - 1.0, 0.0)];
    let plain = topdown::draw(&b, &[]);
    let img = topdown::draw(&b, &[&path]);
    let scale = img.width() as usize / b.grid.width();
    assert!(scale >= 1 && img.height() as usize == b.grid.height() * scale);
    assert!(img.width() >= 600 || img.height() >= 600);
    // The start dot is drawn near the top of the picture (north up): white centre.
    let (u, v) = (
        (i as usize * scale) as u32,
        ((b.grid.height() - 1 - j as usize) * scale) as u32,
    );
    assert_eq!(img.get_pixel(u, v).0, [255, 255, 255]);
    assert_ne!(plain.get_pixel(u, v), img.get_pixel(u, v));
    // Walls are dark.
    assert_eq!(plain.get_pixel(0, 0).0, [40, 40, 46]);
    let b2: Building = b.clone();
    assert_eq!(
        topdown::draw(&b2, &[&path]),
        img,
        "same input, same picture"
    );
}
