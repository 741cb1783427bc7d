//! Exploration metrics (paper Table 1): ADT, maximum geodesic distance from the start, and the
//! collision rate, computed from an episode's pose track on the building's occupancy grid.

use crate::pose::Pose;
use crate::sim::{GeodesicField, OccupancyGrid};
use serde::{Deserialize, Serialize};

/// The figures for one episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExplorationMetrics {
    pub steps: u32,
    pub forwards: u32,
    pub collisions: u32,
    /// Colliding forwards / forwards (0 with no forwards); lower is better.
    pub collision_rate: f32,
    /// Largest geodesic distance from the start reached, metres; higher is better.
    pub max_geodesic_m: f32,
    /// Mean geodesic distance from every free cell to the nearest visited cell, metres; lower
    /// is better. Only cells reachable from the start count (others no robot could cover).
    pub adt_m: f32,
}

impl ExplorationMetrics {
    /// Metrics of an episode whose track is `poses` (start first).
    pub fn compute(
        grid: &OccupancyGrid,
        poses: &[Pose],
        steps: u32,
        forwards: u32,
        collisions: u32,
    ) -> ExplorationMetrics {
        ExplorationMetrics {
            steps,
            forwards,
            collisions,
            collision_rate: collision_rate(forwards, collisions),
            max_geodesic_m: max_geodesic_from_start(grid, poses),
            adt_m: average_distance_to_trajectory(grid, poses),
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
    let (sum, count) = field
        .values()
        .iter()
        .filter(|d| d.is_finite())
        .fold((0.0f64, 0usize), |(s, n), &d| (s + d as f64, n + 1));
    if count == 0 {
        0.0
    } else {
        (sum / count as f64) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Region, RegionKind};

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
        let m = ExplorationMetrics::compute(&g, &track, 2, 2, 0);
        assert_eq!(m.collision_rate, 0.0);
        assert_eq!(max_geodesic_from_start(&g, &[]), 0.0);
    }
}
