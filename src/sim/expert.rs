//! The expert that walks the "walks" videos: a shortest-path follower between random far-apart
//! start and goal places, with an action space different from the robot's (paper Table A1).
//!
//! It plans on the building with obstacles inflated by its radius plus a margin, and a cost that
//! grows near walls, so paths run down the middle of corridors and through doors instead of
//! scraping walls. Each move is a pure turn by ±θ or a pure forward step of x. A forward step is
//! taken only if the swept disc (radius plus a small safety) stays free, so the expert never
//! collides. Only frames go into the dataset; the true moves are kept apart for judging labels.

use crate::action::Action;
use crate::pose::{wrap_angle, Pose};
use crate::sim::building::{keep_largest_component, Building};
use crate::sim::error::SimError;
use crate::sim::geodesic::{clearance, GeodesicField};
use crate::sim::grid::OccupancyGrid;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Expert step sizes for the video split, metres (paper Table A1: 30, 60, 90 cm).
pub const VIDEO_STEPS_M: [f32; 3] = [0.3, 0.6, 0.9];
/// Expert turn angles for the video split, degrees (paper Table A1).
pub const VIDEO_TURNS_DEG: [f32; 4] = [40.0, 30.0, 24.0, 20.0];
/// Camera height range per video, metres (paper Table A1: 80-160 cm).
pub const VIDEO_CAMERA_HEIGHT_M: (f32, f32) = (0.8, 1.6);
/// Camera pitch range per video, degrees (paper Table A1: -35° to -5°).
pub const VIDEO_CAMERA_PITCH_DEG: (f32, f32) = (-35.0, -5.0);

/// How the expert moves and plans.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpertSettings {
    /// Length of one forward move, metres.
    pub step_m: f32,
    /// One turn, degrees.
    pub turn_deg: f32,
    /// Radius of the expert's body, metres (the robot's, so it fits where the robot fits).
    pub radius_m: f32,
    /// Extra room kept from walls when planning, metres.
    pub clearance_m: f32,
    /// Shortest path length from start to each goal, at least, metres.
    pub min_goal_m: f32,
}

impl ExpertSettings {
    pub fn new(step_m: f32, turn_deg: f32, radius_m: f32) -> ExpertSettings {
        ExpertSettings {
            step_m,
            turn_deg,
            radius_m,
            clearance_m: 0.12,
            min_goal_m: 8.0,
        }
    }

    /// Step and turn drawn from the video split's lists (the paper fixes them per building).
    pub fn sample_video(radius_m: f32, rng: &mut impl Rng) -> ExpertSettings {
        let step = VIDEO_STEPS_M[rng.random_range(0..VIDEO_STEPS_M.len())];
        let turn = VIDEO_TURNS_DEG[rng.random_range(0..VIDEO_TURNS_DEG.len())];
        ExpertSettings::new(step, turn, radius_m)
    }

    /// Names the first setting out of range.
    pub fn validate(&self) -> Result<(), SimError> {
        let check = |ok: bool, key: &'static str, value: f32, expected: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(SimError::Setting {
                    key,
                    value: value.to_string(),
                    expected,
                })
            }
        };
        check(
            self.step_m > 0.0 && self.step_m <= 2.0,
            "expert.step_m",
            self.step_m,
            "expected 0 < step <= 2 m",
        )?;
        check(
            self.turn_deg >= 1.0 && self.turn_deg <= 90.0,
            "expert.turn_deg",
            self.turn_deg,
            "expected 1 <= turn <= 90 degrees",
        )?;
        check(
            self.radius_m > 0.0 && self.radius_m <= 1.0,
            "expert.radius_m",
            self.radius_m,
            "expected 0 < radius <= 1 m",
        )?;
        check(
            (0.0..=1.0).contains(&self.clearance_m),
            "expert.clearance_m",
            self.clearance_m,
            "expected 0 <= clearance <= 1 m",
        )?;
        check(
            (0.0..=500.0).contains(&self.min_goal_m),
            "expert.min_goal_m",
            self.min_goal_m,
            "expected 0 <= distance <= 500 m",
        )
    }
}

/// Camera height (metres) and pitch (degrees) for one video, uniform over the paper's ranges.
pub fn sample_video_camera(rng: &mut impl Rng) -> (f32, f32) {
    (
        rng.random_range(VIDEO_CAMERA_HEIGHT_M.0..=VIDEO_CAMERA_HEIGHT_M.1),
        rng.random_range(VIDEO_CAMERA_PITCH_DEG.0..=VIDEO_CAMERA_PITCH_DEG.1),
    )
}

/// One expert move: a pure turn (`forward_m` 0) or a pure forward step (`turn_rad` 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpertStep {
    pub pose_before: Pose,
    pub forward_m: f32,
    /// Counter-clockwise positive.
    pub turn_rad: f32,
    pub pose_after: Pose,
}

impl ExpertStep {
    /// The move in the robot's action space: left, right or forward (the expert never stays).
    pub fn robot_action(&self) -> Action {
        if self.forward_m > 0.0 {
            Action::Forward
        } else if self.turn_rad > 0.0 {
            Action::Left
        } else {
            Action::Right
        }
    }
}

/// A walk and what it was aiming for.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpertWalk {
    pub steps: Vec<ExpertStep>,
    /// Every goal the walk aimed at, in order (world metres); the last may not be reached.
    pub goals: Vec<(f32, f32)>,
    /// How many of `goals` were reached.
    pub goals_reached: usize,
}

impl ExpertWalk {
    /// The `len + 1` poses: the start, then the pose after each move.
    pub fn poses(&self) -> Vec<Pose> {
        poses(&self.steps)
    }
}

/// The start pose followed by the pose after each move.
pub fn poses(steps: &[ExpertStep]) -> Vec<Pose> {
    steps
        .first()
        .map(|s| s.pose_before)
        .into_iter()
        .chain(steps.iter().map(|s| s.pose_after))
        .collect()
}

/// Walk of exactly `len` moves from a random start, re-targeting a new far goal when one is
/// reached. The final pose is the last step's `pose_after`.
pub fn walk(
    building: &Building,
    settings: &ExpertSettings,
    len: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<ExpertStep>, SimError> {
    Ok(ExpertPlanner::new(building, settings)?
        .walk(len, rng)?
        .steps)
}

/// Safety kept beyond the radius when checking the real (not inflated) building before a step.
const STEP_SAFETY_M: f32 = 0.03;
/// Clearance (metres) below which the wall cost starts to grow, and its weight.
const PREFERRED_CLEARANCE_M: f32 = 1.0;
const WALL_COST: f32 = 4.0;
/// How far ahead along the path the expert looks for a point it can head straight for.
const LOOKAHEAD_M: f32 = 3.0;
/// Goals are looked for within this many times `min_goal_m` of path cost.
const GOAL_COST_FACTOR: f32 = 3.0;
/// Goal candidates tried before taking the best seen.
const GOAL_TRIES: usize = 24;

/// The expert's view of one building, reusable across many walks (the inflated grid and the
/// wall cost are computed once).
pub struct ExpertPlanner<'a> {
    building: &'a Building,
    settings: ExpertSettings,
    /// The building with obstacles inflated by radius + clearance, largest component only.
    inflated: OccupancyGrid,
    /// Metres from each cell centre to the nearest occupied cell centre.
    room: Vec<f32>,
    cost: Vec<f32>,
    free: Vec<(i64, i64)>,
}

impl<'a> ExpertPlanner<'a> {
    pub fn new(
        building: &'a Building,
        settings: &ExpertSettings,
    ) -> Result<ExpertPlanner<'a>, SimError> {
        settings.validate()?;
        let grid = &building.grid;
        let room = clearance(grid);
        // A cell centre this far from any occupied centre keeps the disc clear of that cell.
        let needed = settings.radius_m + settings.clearance_m + grid.cell_m();
        let mut inflated = grid.clone();
        let cost: Vec<f32> = room
            .iter()
            .map(|&r| {
                1.0 + WALL_COST * ((PREFERRED_CLEARANCE_M - r) / PREFERRED_CLEARANCE_M).max(0.0)
            })
            .collect();
        for (k, &r) in room.iter().enumerate() {
            if r < needed {
                inflated.set_free(k % grid.width(), k / grid.width(), false);
            }
        }
        keep_largest_component(&mut inflated);
        let free: Vec<(i64, i64)> = inflated
            .occupied()
            .iter()
            .enumerate()
            .filter(|(_, o)| !**o)
            .map(|(k, _)| ((k % grid.width()) as i64, (k / grid.width()) as i64))
            .collect();
        let min_cells = (4.0 / (grid.cell_m() * grid.cell_m())) as usize;
        if free.len() < min_cells {
            return Err(SimError::NotEnoughSpace {
                building: building.name.clone(),
                message: format!(
                    "an expert of radius {} m keeping {} m from walls has {:.1} m² to walk in; it needs at least 4 m²",
                    settings.radius_m,
                    settings.clearance_m,
                    free.len() as f32 * grid.cell_m() * grid.cell_m()
                ),
            });
        }
        Ok(ExpertPlanner {
            building,
            settings: settings.clone(),
            inflated,
            room,
            cost,
            free,
        })
    }

    /// A random start pose with room to plan (on the inflated grid), uniform heading.
    pub fn random_start(&self, rng: &mut ChaCha8Rng) -> Pose {
        let (i, j) = self.free[rng.random_range(0..self.free.len())];
        let (x, y) = self.building.grid.centre_of(i, j);
        Pose::new(
            x,
            y,
            rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
        )
    }

    /// A walk of exactly `len` moves from a random start.
    pub fn walk(&self, len: usize, rng: &mut ChaCha8Rng) -> Result<ExpertWalk, SimError> {
        let start = self.random_start(rng);
        self.walk_from(start, len, rng)
    }

    /// A walk of exactly `len` moves from `start` (which should have room for the expert).
    pub fn walk_from(
        &self,
        start: Pose,
        len: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<ExpertWalk, SimError> {
        let turn = self.settings.turn_deg.to_radians();
        let step = self.settings.step_m;
        let reach = (0.75 * step).max(0.5);
        // Moves without getting further along the path before the expert gives up on a goal.
        let patience = (2.0 * std::f32::consts::TAU / turn) as usize + 8;
        let mut pose = start;
        let mut steps = Vec::with_capacity(len);
        let mut goals = Vec::new();
        let mut goals_reached = 0;
        let mut route = self.new_route(pose, rng);
        goals.push(route.goal());
        // A heading the expert committed to after a blocked step: turn to it, then go.
        let mut committed: Option<f32> = None;
        let mut since_progress = 0;
        while steps.len() < len {
            let (gx, gy) = route.goal();
            let reached = (pose.x - gx).hypot(pose.y - gy) <= reach;
            if reached || since_progress > patience {
                goals_reached += usize::from(reached);
                route = self.new_route(pose, rng);
                goals.push(route.goal());
                committed = None;
                since_progress = 0;
            }
            let before = route.progress;
            if route.track(pose, step) > MAX_OFF_PATH_M {
                route = self.replan(pose, route.goal_cell, rng);
            }
            if route.progress > before {
                since_progress = 0;
            } else {
                since_progress += 1;
            }
            let desired = committed.unwrap_or_else(|| self.heading_along(&route, pose));
            let error = wrap_angle(desired - pose.heading);
            let mut turn_rad = 0.0;
            if error.abs() > turn / 2.0 {
                turn_rad = turn * error.signum();
            } else if !self.forward_is_free(pose, pose.heading) {
                committed = self.best_free_heading(&route, pose, turn);
                let e = committed.map_or(error, |h| wrap_angle(h - pose.heading));
                // Turn towards the chosen heading; with none free, keep turning one way.
                turn_rad = turn * if e < 0.0 { -1.0 } else { 1.0 };
            } else {
                committed = None;
            }
            let (forward_m, after) = if turn_rad == 0.0 {
                let (dx, dy) = pose.direction();
                (
                    step,
                    Pose::new(pose.x + step * dx, pose.y + step * dy, pose.heading),
                )
            } else {
                (0.0, Pose::new(pose.x, pose.y, pose.heading + turn_rad))
            };
            steps.push(ExpertStep {
                pose_before: pose,
                forward_m,
                turn_rad,
                pose_after: after,
            });
            pose = after;
        }
        Ok(ExpertWalk {
            steps,
            goals,
            goals_reached,
        })
    }

    /// Whether a forward step from `pose` along `heading` keeps the disc (plus safety) free.
    fn forward_is_free(&self, pose: Pose, heading: f32) -> bool {
        let step = self.settings.step_m;
        let to = (pose.x + step * heading.cos(), pose.y + step * heading.sin());
        self.building
            .segment_is_free((pose.x, pose.y), to, self.settings.radius_m + STEP_SAFETY_M)
    }

    /// The disc (plus safety) can travel straight from the pose to `p`. Conservative and fast:
    /// marches along the segment by the clearance left at each point (sphere tracing), so
    /// anything it accepts [`Building::segment_is_free`] accepts too.
    fn in_sight(&self, pose: Pose, p: (f32, f32)) -> bool {
        let g = &self.building.grid;
        let c = g.cell_m();
        let length = (p.0 - pose.x).hypot(p.1 - pose.y);
        if !length.is_finite() {
            return false;
        }
        let (ux, uy) = if length > 0.0 {
            ((p.0 - pose.x) / length, (p.1 - pose.y) / length)
        } else {
            (0.0, 0.0)
        };
        // A point is within c·√2/2 of its cell centre, and an occupied cell reaches c·√2/2
        // beyond its own centre.
        let needed = self.settings.radius_m + STEP_SAFETY_M + c * std::f32::consts::SQRT_2;
        let mut t = 0.0;
        loop {
            let (x, y) = (pose.x + t * ux, pose.y + t * uy);
            let (i, j) = g.cell_of(x, y);
            if !g.contains(i, j) {
                return false;
            }
            let spare = self.room[g.index(i as usize, j as usize)] - needed;
            if spare < 0.0 {
                return false;
            }
            if t >= length {
                return true;
            }
            t = (t + spare.max(0.5 * c)).min(length);
        }
    }

    /// The heading towards the farthest point of the path ahead (up to the lookahead) that the
    /// expert can reach in a straight line.
    fn heading_along(&self, route: &Route, pose: Pose) -> f32 {
        let mut aim = route.path[route.progress];
        let mut k = route.progress;
        while k + 1 < route.path.len() {
            // Check sight every few cells: the path is smooth and the check is the cost here.
            k = (k + SIGHT_STRIDE).min(route.path.len() - 1);
            let p = route.path[k];
            if (p.0 - pose.x).hypot(p.1 - pose.y) > LOOKAHEAD_M || !self.in_sight(pose, p) {
                break;
            }
            aim = p;
        }
        if (aim.0 - pose.x).hypot(aim.1 - pose.y) < 1e-3 {
            return pose.heading;
        }
        (aim.1 - pose.y).atan2(aim.0 - pose.x)
    }

    /// Among the headings a few turns away, the one whose free forward step lands farthest
    /// along the path and closest to it (fewest turns breaking ties).
    fn best_free_heading(&self, route: &Route, pose: Pose, turn: f32) -> Option<f32> {
        let n = (std::f32::consts::PI / turn).ceil() as i32;
        let step = self.settings.step_m;
        let cell = self.building.grid.cell_m();
        (-n..=n)
            .filter(|k| *k != 0)
            .filter_map(|k| {
                let h = pose.heading + k as f32 * turn;
                if !self.forward_is_free(pose, h) {
                    return None;
                }
                let landing = (pose.x + step * h.cos(), pose.y + step * h.sin());
                let (index, off) = route.nearest_ahead(landing, step);
                let score = -(index as f32) * cell + 2.0 * off + 0.01 * k.abs() as f32;
                Some((score, h))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, h)| h)
    }

    /// The inflated-grid cell nearest the pose (the pose's own cell when it is on it).
    fn cell_near(&self, pose: Pose) -> (i64, i64) {
        let g = &self.building.grid;
        let (i, j) = g.cell_of(pose.x, pose.y);
        if self.inflated.is_free(i, j) {
            return (i, j);
        }
        let reach = ((self.settings.clearance_m + 0.3) / g.cell_m()).ceil() as i64 + 2;
        let mut best = ((i, j), i64::MAX);
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let d2 = di * di + dj * dj;
                if self.inflated.is_free(i + di, j + dj) && d2 < best.1 {
                    best = ((i + di, j + dj), d2);
                }
            }
        }
        best.0
    }

    /// A route from `pose` to a new goal whose path is at least `min_goal_m` long and not a
    /// straight line (longer than the crow flies, or far); the best of a few tries otherwise.
    /// Goals are drawn from the free space within a few times `min_goal_m` of the pose, which
    /// keeps the search local on a big floor.
    fn new_route(&self, pose: Pose, rng: &mut ChaCha8Rng) -> Route {
        let g = &self.building.grid;
        let min_goal = self.settings.min_goal_m;
        let limit = GOAL_COST_FACTOR * min_goal.max(1.0);
        let field = GeodesicField::from_sources_weighted_within(
            &self.inflated,
            &[self.cell_near(pose)],
            &self.cost,
            limit,
        );
        let w = g.width();
        // Costs are at least path lengths, so a cheaper cell is surely nearer than min_goal.
        let far: Vec<(i64, i64)> = field
            .values()
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite() && **v >= min_goal)
            .map(|(k, _)| ((k % w) as i64, (k / w) as i64))
            .collect();
        let mut best: Option<(f32, (i64, i64))> = None;
        for _ in 0..if far.is_empty() { 0 } else { GOAL_TRIES } {
            let cell = far[rng.random_range(0..far.len())];
            let goal = g.centre_of(cell.0, cell.1);
            let length = path_length(&field, g, cell);
            let crow = (goal.0 - pose.x).hypot(goal.1 - pose.y);
            let winding = length >= 1.15 * crow || crow >= 2.0 * min_goal;
            if length >= min_goal && winding {
                return Route::from_field(&field, g, cell);
            }
            let score = length.min(min_goal) + if winding { 1.0 } else { 0.0 };
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, cell));
            }
        }
        // A small floor: the farthest place there is.
        let cell = best
            .map(|(_, c)| c)
            .or_else(|| field.farthest().map(|(c, _)| c))
            .unwrap_or_else(|| self.cell_near(pose));
        Route::from_field(&field, g, cell)
    }

    /// A fresh route from `pose` to the same goal (after straying from the path).
    fn replan(&self, pose: Pose, goal: (i64, i64), rng: &mut ChaCha8Rng) -> Route {
        // The goal was within the limit from a place this close by; twice the limit is plenty.
        let limit = 2.0 * GOAL_COST_FACTOR * self.settings.min_goal_m.max(1.0);
        let field = GeodesicField::from_sources_weighted_within(
            &self.inflated,
            &[self.cell_near(pose)],
            &self.cost,
            limit,
        );
        if field.distance(goal.0, goal.1).is_finite() {
            Route::from_field(&field, &self.building.grid, goal)
        } else {
            self.new_route(pose, rng)
        }
    }
}

/// Cells skipped between line-of-sight checks along the path.
const SIGHT_STRIDE: usize = 4;
/// Farther than this from its path, the expert plans again.
const MAX_OFF_PATH_M: f32 = 1.0;

/// A planned path (cell centres from the start to the goal) and how far along it the expert is.
struct Route {
    path: Vec<(f32, f32)>,
    goal_cell: (i64, i64),
    progress: usize,
}

impl Route {
    /// The path to `goal` down a field whose source is the start.
    fn from_field(field: &GeodesicField, grid: &OccupancyGrid, goal: (i64, i64)) -> Route {
        let mut cells = vec![goal];
        let mut cell = goal;
        while let Some(next) = field.downhill(cell.0, cell.1) {
            cells.push(next);
            cell = next;
        }
        cells.reverse();
        Route {
            path: cells.iter().map(|&(i, j)| grid.centre_of(i, j)).collect(),
            goal_cell: goal,
            progress: 0,
        }
    }

    fn goal(&self) -> (f32, f32) {
        self.path[self.path.len() - 1]
    }

    /// The path point nearest `p` in a window ahead of the progress, and its distance.
    fn nearest_ahead(&self, p: (f32, f32), step: f32) -> (usize, f32) {
        let window = ((2.0 * step + 1.0) / crate::sim::grid::CELL_M) as usize + 10;
        let end = (self.progress + window).min(self.path.len());
        (self.progress..end)
            .map(|k| (k, (self.path[k].0 - p.0).hypot(self.path[k].1 - p.1)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((self.progress, f32::INFINITY))
    }

    /// Moves the progress to the path point nearest the pose; returns the distance to it.
    fn track(&mut self, pose: Pose, step: f32) -> f32 {
        let (k, off) = self.nearest_ahead((pose.x, pose.y), step);
        self.progress = k;
        off
    }
}

/// Length in metres of the downhill path from `cell` to the field's source (infinite if the
/// cell is not on the field).
fn path_length(field: &GeodesicField, grid: &OccupancyGrid, mut cell: (i64, i64)) -> f32 {
    if !field.distance(cell.0, cell.1).is_finite() {
        return f32::INFINITY;
    }
    let mut length = 0.0;
    while let Some(next) = field.downhill(cell.0, cell.1) {
        let diagonal = next.0 != cell.0 && next.1 != cell.1;
        length += grid.cell_m()
            * if diagonal {
                std::f32::consts::SQRT_2
            } else {
                1.0
            };
        cell = next;
    }
    length
}
