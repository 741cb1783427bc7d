//! Geodesic distance fields on small hand-made maps, where the answers are known exactly.

use vmsr_sim::{GeodesicField, OccupancyGrid, Region, RegionKind};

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
    let room = vmsr_runtime::map::geodesic::clearance(&g);
    let at = |i: usize, j: usize| room[j * g.width() + i];
    assert!(close(at(0, 0), 0.0));
    assert!(close(at(1, 2), C));
    assert!(close(at(3, 2), 2.0 * C));
}

/// A seeded random map (walls with the given density) and a random cost of at least 1.
fn random_map(seed: u64, w: usize, h: usize, density: f64) -> (OccupancyGrid, Vec<f32>) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let region = Region {
        id: 0,
        kind: RegionKind::Room,
        name: "r".into(),
    };
    let mut g = OccupancyGrid::new(w, h, C, (-1.0, 2.0), vec![region]);
    for j in 0..h {
        for i in 0..w {
            g.set_free(i, j, rng.random::<f64>() >= density);
        }
    }
    let cost = (0..w * h).map(|_| rng.random_range(1.0..5.0f32)).collect();
    (g, cost)
}

#[test]
fn bucket_search_agrees_with_the_reference_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    use vmsr_runtime::map::geodesic::WeightedSearch;
    for seed in 0..16u64 {
        let (g, cost) = random_map(seed, 21 + 3 * seed as usize, 19, 0.05 + 0.03 * seed as f64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(50 + seed);
        // One search reused for several limits and source sets, as a planner uses it.
        let mut search = WeightedSearch::new(&g, &cost);
        for round in 0..4 {
            let sources: Vec<(i64, i64)> = (0..1 + (seed + round) % 3)
                .map(|_| {
                    (
                        rng.random_range(-1..g.width() as i64 + 1),
                        rng.random_range(-1..20),
                    )
                })
                .collect();
            let limit = [f32::INFINITY, 0.4, 1.3, 0.0][round as usize];
            let reference = GeodesicField::from_sources_weighted_within(&g, &sources, &cost, limit);
            let fast = search.run(&sources, limit, None);
            for (k, (a, b)) in fast.values().iter().zip(reference.values()).enumerate() {
                assert!(
                    a.to_bits() == b.to_bits(),
                    "seed {seed} round {round} cell {k}: {a} vs {b}"
                );
            }
            let settled = search.settled();
            let finite = reference.values().iter().filter(|v| v.is_finite()).count();
            assert_eq!(settled.len(), finite, "seed {seed} round {round}");
            assert!(settled
                .iter()
                .all(|&k| reference.values()[k as usize].is_finite()));
        }
    }
}

#[test]
fn bucket_search_with_a_target_stops_early_and_its_path_is_shortest() {
    use vmsr_runtime::map::geodesic::WeightedSearch;
    let (mut g, cost) = random_map(7, 60, 40, 0.08);
    g.set_free(1, 1, true);
    let full = GeodesicField::from_sources_weighted(&g, &[(1, 1)], &cost);
    let mut search = WeightedSearch::new(&g, &cost);
    let all = search.run(&[(1, 1)], f32::INFINITY, None).clone();
    assert_eq!(&all, &full);
    let everything = search.settled().len();
    // A reachable cell about half way out.
    let (target, _) = full
        .values()
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(k, v)| ((k % 60) as i64, (k / 60) as i64, *v))
        .min_by(|a, b| (a.2 - 1.5).abs().total_cmp(&(b.2 - 1.5).abs()))
        .map(|(i, j, v)| ((i, j), v))
        .unwrap();
    let early = search.run(&[(1, 1)], f32::INFINITY, Some(target));
    assert_eq!(
        early.distance(target.0, target.1).to_bits(),
        full.distance(target.0, target.1).to_bits()
    );
    // Downhill from the target walks the same exact costs to the source.
    let mut cell = target;
    while let Some(next) = early.downhill(cell.0, cell.1) {
        assert_eq!(
            early.distance(next.0, next.1).to_bits(),
            full.distance(next.0, next.1).to_bits()
        );
        cell = next;
    }
    assert_eq!(cell, (1, 1));
    assert!(search.settled().len() < everything);
    // Every finite value left is exact.
    let early = search.field();
    for (a, b) in early.values().iter().zip(full.values()) {
        assert!(a.is_infinite() || a.to_bits() == b.to_bits());
    }
}
