//! Geodesic distance fields on small hand-made maps, where the answers are known exactly.

use vmsr::sim::{GeodesicField, OccupancyGrid, Region, RegionKind};

const C: f32 = 0.05;

/// A grid from ASCII art: `#` occupied, anything else free; the first line is the north row.
fn grid(rows: &[&str]) -> OccupancyGrid {
    let h = rows.len();
    let w = rows[0].len();
    let region = Region {
        id: 0,
        kind: RegionKind::Room,
        name: "room".into(),
    };
    let mut g = OccupancyGrid::new(w, h, C, (0.0, 0.0), vec![region]);
    for (r, row) in rows.iter().enumerate() {
        for (i, ch) in row.chars().enumerate() {
            g.set_free(i, h - 1 - r, ch != '#');
        }
    }
    g
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-5
}

#[test]
fn straight_corridor_counts_cells() {
    let g = grid(&["........"]);
    let f = GeodesicField::from_sources(&g, &[(0, 0)]);
    for i in 0..8 {
        assert!(
            close(f.distance(i, 0), i as f32 * C),
            "cell {i}: {}",
            f.distance(i, 0)
        );
    }
    assert_eq!(f.values().len(), 8);
    assert!(f.distance(8, 0).is_infinite() && f.distance(-1, 0).is_infinite());
}

#[test]
fn open_room_uses_diagonals() {
    let g = grid(&["....", "....", "....", "...."]);
    let f = GeodesicField::from_sources(&g, &[(0, 0)]);
    let s2 = std::f32::consts::SQRT_2;
    assert!(close(f.distance(3, 3), 3.0 * s2 * C));
    // Two diagonal moves and one straight move.
    assert!(close(f.distance(3, 2), (2.0 * s2 + 1.0) * C));
    assert!(close(f.distance_at(3.5 * C, 3.5 * C), 3.0 * s2 * C));
}

#[test]
fn wall_forces_a_detour_and_corners_cannot_be_cut() {
    // A wall with a gap at the top: from the bottom-left to the bottom-right the path goes up
    // through the gap. Diagonals past the wall's end are not allowed.
    let g = grid(&[
        ".....", //
        "..#..", "..#..", "..#..",
    ]);
    let f = GeodesicField::from_sources(&g, &[(0, 0)]);
    // (0,0) -> (1,1) -> (1,2) diag+straight, (1,2) -> (1,3) straight (no corner cut past
    // (2,2)), (1,3) -> (2,3) -> (3,3) straight, (3,3) -> (3,2) straight, (3,2) -> (4,1) diag,
    // (4,1) -> (4,0) straight.
    let s2 = std::f32::consts::SQRT_2;
    let expected = (2.0 * s2 + 6.0) * C;
    assert!(
        close(f.distance(4, 0), expected),
        "{} vs {expected}",
        f.distance(4, 0)
    );
    assert!(
        f.distance(2, 0).is_infinite(),
        "occupied cells are infinite"
    );
}

#[test]
fn unreachable_space_is_infinite_and_sources_combine() {
    let g = grid(&["..#..", "..#..", "..#.."]);
    let f = GeodesicField::from_sources(&g, &[(0, 0)]);
    assert!(f.distance(4, 0).is_infinite());
    assert!(f.farthest().is_some_and(|(_, d)| d.is_finite()));
    let both = GeodesicField::from_sources(&g, &[(0, 0), (4, 2), (2, 1)]);
    assert!(close(both.distance(4, 0), 2.0 * C));
    assert!(close(both.distance(1, 0), C));
    // An occupied source is ignored.
    assert!(both.distance(2, 1).is_infinite());
}

#[test]
fn downhill_walks_to_the_source() {
    let g = grid(&["......", ".####.", "......"]);
    let f = GeodesicField::from_sources(&g, &[(0, 0)]);
    let mut cell = (5, 2);
    let mut steps = 0;
    while let Some(next) = f.downhill(cell.0, cell.1) {
        assert!(g.is_free(next.0, next.1));
        assert!(f.distance(next.0, next.1) < f.distance(cell.0, cell.1));
        cell = next;
        steps += 1;
    }
    assert_eq!(cell, (0, 0));
    assert!(steps >= 5);
}

#[test]
fn weighted_within_limit_stops_and_stays_exact() {
    let g = grid(&["..........", ".........."]);
    let cost = vec![2.0; 20];
    let f = GeodesicField::from_sources_weighted_within(&g, &[(0, 0)], &cost, 5.0 * 2.0 * C + 1e-4);
    assert!(close(f.distance(5, 0), 5.0 * 2.0 * C));
    assert!(f.distance(7, 0).is_infinite());
    let full = GeodesicField::from_sources_weighted(&g, &[(0, 0)], &cost);
    assert!(close(full.distance(9, 0), 9.0 * 2.0 * C));
}

#[test]
fn clearance_is_distance_to_the_nearest_wall() {
    let g = grid(&["#######", "#.....#", "#.....#", "#.....#", "#######"]);
    let room = vmsr::sim::geodesic::clearance(&g);
    let at = |i: usize, j: usize| room[j * g.width() + i];
    assert!(close(at(0, 0), 0.0));
    assert!(close(at(1, 2), C));
    assert!(close(at(3, 2), 2.0 * C));
}
