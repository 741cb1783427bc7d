//! The expert that walks the "walks" videos: a shortest-path follower between random far-apart
//! start and goal places, with an action space different from the robot's (paper Table A1).
//!
//! It plans on the building with obstacles inflated by its radius plus a margin, and a cost that
//! grows near walls, so paths run down the middle of corridors and through doors instead of
//! scraping walls. It plans on cells of [`PLAN_CELLS`]² building cells (10 cm), each free only
//! if all its building cells are, with a bucket-queue search that keeps its buffers. Each move
//! is a pure turn by ±θ or a pure forward step of x. A forward step is taken only if the swept
//! disc (radius plus a small safety) stays free, so the expert never collides. Only frames go into the dataset; the true moves are kept apart for judging labels.

use crate::error::SimError;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::sync::{Mutex, MutexGuard};
use vmsr_runtime::action::Action;
use vmsr_runtime::map::geodesic::{clearance, GeodesicField, WeightedSearch};
use vmsr_runtime::map::grid::OccupancyGrid;
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::{wrap_angle, Pose};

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
    /// Turn only where the path bends or the expert has drifted off it, as a person walks down
    /// a corridor; false turns whenever the aim is over half a turn away, which zigzags along
    /// any path between the discrete headings.
    pub straight_runs: bool,
    /// Chance per move, while following its path, that the walker walks straight up to
    /// whatever is ahead (shortening its last step) until a robot's next step would bump, then
    /// turns away to a new goal, as a person walks to a wall, a desk or a corridor's end. 0 never: a planner that keeps its clearance never shows a camera
    /// the views that come just before a bump, nor what a walker does there.
    pub approach_rate: f32,
    /// Chance per walk that it starts facing an obstacle a step ahead, as if the walker had
    /// strayed there, so that its first moves are the turns that recover: views of what is
    /// close ahead, labelled with what a person does there, without walking at it. 0 never.
    pub recovery_rate: f32,
}

impl ExpertSettings {
    pub fn new(step_m: f32, turn_deg: f32, radius_m: f32) -> ExpertSettings {
        ExpertSettings {
            step_m,
            turn_deg,
            radius_m,
            clearance_m: 0.12,
            min_goal_m: 8.0,
            straight_runs: true,
            approach_rate: 0.0,
            recovery_rate: 0.0,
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
        )?;
        check(
            (0.0..=1.0).contains(&self.recovery_rate),
            "expert.recovery_rate",
            self.recovery_rate,
            "expected a chance per walk, 0 to 1",
        )?;
        check(
            (0.0..=1.0).contains(&self.approach_rate),
            "expert.approach_rate",
            self.approach_rate,
            "expected a chance per move, 0 to 1",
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
    /// How many approaches (see [`ExpertSettings::approach_rate`]) the walk made.
    pub approaches: usize,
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
/// An approach walks up to this far short of contact (free run left ahead of the disc plus
/// safety), then turns away: just over the robot's 0.4 m step (`firmware_config`'s `step_m`),
/// so the turn comes where the robot's next step would nearly bump, and no forward move of an
/// approach starts where the robot's would bump. (Walking on to 0.05-0.4 m before turning
/// measured worse: more forward moves at walls the robot cannot tell apart from far ones.)
const APPROACH_STOP_M: f32 = 0.45;
/// Random starts tried for one that faces an obstacle ([`ExpertSettings::recovery_rate`]).
const RECOVERY_TRIES: usize = 400;

/// The shortest forward move an approach takes.
const APPROACH_MIN_STEP_M: f32 = 0.05;
/// Moves an approach may take before the walker gives up on reaching anything.
const APPROACH_MAX_MOVES: usize = 30;
/// Clearance (metres) below which the wall cost starts to grow, and its weight.
const PREFERRED_CLEARANCE_M: f32 = 1.0;
const WALL_COST: f32 = 4.0;
/// How far ahead along the path the expert looks for a point it can head straight for.
const LOOKAHEAD_M: f32 = 3.0;
/// Goals are looked for within this many times `min_goal_m` of path cost.
const GOAL_COST_FACTOR: f32 = 3.0;
/// Goal candidates tried before taking the best seen.
const GOAL_TRIES: usize = 24;
/// Building cells per side of one planning cell. A planning cell is free only if all its
/// building cells are free on the inflated grid, so a passage survives if its inflated free
/// band is at least 2·PLAN_CELLS - 1 cells wide: 3 cells (15 cm) here, where the narrowest
/// generated door (0.9 m) leaves 4 to 6. Planning works on a quarter of the cells.
pub const PLAN_CELLS: usize = 2;

/// The expert's view of one building, reusable across many walks (the inflated grid and the
/// wall cost are computed once).
pub struct ExpertPlanner<'a> {
    building: &'a Building,
    settings: ExpertSettings,
    /// The planning grid: cells of PLAN_CELLS² building cells, free where all of them are free
    /// with obstacles inflated by radius + clearance, largest component only.
    plan: OccupancyGrid,
    /// Metres from each building cell centre to the nearest occupied cell centre.
    room: Vec<f32>,
    /// Free planning cells (row-major indices): starts are drawn from their building cells.
    free: Vec<u32>,
    /// The search over the planning grid with its wall cost, buffers reused goal after goal.
    scratch: Mutex<Scratch>,
}

/// Buffers kept between searches.
struct Scratch {
    search: WeightedSearch,
    /// Goal candidates of the last goal search (planning-cell indices).
    far: Vec<u32>,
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
        let (plan, cost) = planning_grid(grid, &room, needed);
        let free: Vec<u32> = plan
            .occupied()
            .iter()
            .enumerate()
            .filter(|(_, o)| !**o)
            .map(|(k, _)| k as u32)
            .collect();
        let area = plan.cell_m() * plan.cell_m();
        if (free.len() as f32) * area < 4.0 {
            return Err(SimError::NotEnoughSpace {
                building: building.name.clone(),
                message: format!(
                    "an expert of radius {} m keeping {} m from walls has {:.1} m² to walk in; it needs at least 4 m²",
                    settings.radius_m,
                    settings.clearance_m,
                    free.len() as f32 * area
                ),
            });
        }
        let scratch = Mutex::new(Scratch {
            search: WeightedSearch::new(&plan, &cost),
            far: Vec::new(),
        });
        Ok(ExpertPlanner {
            building,
            settings: settings.clone(),
            plan,
            room,
            free,
            scratch,
        })
    }

    /// A random start pose with room to plan, uniform over the building cells of the free
    /// planning cells, uniform heading.
    pub fn random_start(&self, rng: &mut ChaCha8Rng) -> Pose {
        let k = self.free[rng.random_range(0..self.free.len())] as usize;
        let sub = rng.random_range(0..PLAN_CELLS * PLAN_CELLS);
        let w = self.plan.width();
        let i = ((k % w) * PLAN_CELLS + sub % PLAN_CELLS) as i64;
        let j = ((k / w) * PLAN_CELLS + sub / PLAN_CELLS) as i64;
        let (x, y) = self.building.grid.centre_of(i, j);
        Pose::new(
            x,
            y,
            rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
        )
    }

    /// A walk of exactly `len` moves from a random start, already facing along its path (within
    /// half a turn): a person filming starts off walking, and no picture predicts how a random
    /// start heading would be turned in place to meet the path.
    pub fn walk(&self, len: usize, rng: &mut ChaCha8Rng) -> Result<ExpertWalk, SimError> {
        // Drawn only where recoveries are on, so walks without them keep their bytes.
        if self.settings.recovery_rate > 0.0 && rng.random_bool(self.settings.recovery_rate as f64)
        {
            if let Some(start) = self.start_facing_an_obstacle(rng) {
                return self.walk_from(start, len, rng);
            }
        }
        let start = self.random_start(rng);
        let route = self.new_route(start, rng);
        let half = self.settings.turn_deg.to_radians() / 2.0;
        let heading = self.heading_along(&route, start) + rng.random_range(-half..half);
        self.walk_route(Pose::new(start.x, start.y, heading), route, len, rng)
    }

    /// A random start (as [`ExpertPlanner::random_start`]) turned to face something that a
    /// step ahead would come too close to; `None` if no such pose turns up in a few hundred
    /// tries (a building of open halls).
    fn start_facing_an_obstacle(&self, rng: &mut ChaCha8Rng) -> Option<Pose> {
        let turn = self.settings.turn_deg.to_radians();
        let headings = (std::f32::consts::TAU / turn).round().max(1.0) as usize;
        for _ in 0..RECOVERY_TRIES {
            let p = self.random_start(rng);
            let offset = rng.random_range(-turn / 2.0..turn / 2.0);
            let blocked: Vec<f32> = (0..headings)
                .map(|k| wrap_angle(k as f32 * turn + offset))
                .filter(|&h| !self.forward_is_free(Pose::new(p.x, p.y, h), h))
                .collect();
            if !blocked.is_empty() {
                let h = blocked[rng.random_range(0..blocked.len())];
                return Some(Pose::new(p.x, p.y, h));
            }
        }
        None
    }

    /// A walk of exactly `len` moves from `start` (which should have room for the expert).
    pub fn walk_from(
        &self,
        start: Pose,
        len: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<ExpertWalk, SimError> {
        let route = self.new_route(start, rng);
        self.walk_route(start, route, len, rng)
    }

    fn walk_route(
        &self,
        start: Pose,
        mut route: Route,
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
        let mut goals = vec![route.goal()];
        let mut goals_reached = 0;
        // A heading the expert committed to after a blocked step: turn to it, then go.
        let mut committed: Option<f32> = None;
        let mut since_progress = 0;
        // Moves left in an approach (walking straight at what is ahead), if one is under way.
        let mut approach: Option<usize> = None;
        let mut approaches = 0;
        while steps.len() < len {
            if approach.is_none()
                && self.settings.approach_rate > 0.0
                && rng.random_bool(self.settings.approach_rate as f64)
            {
                approach = Some(APPROACH_MAX_MOVES);
                approaches += 1;
            }
            if let Some(left) = approach {
                // Strides up to APPROACH_STOP_M short of contact, the last one shortened.
                let free = self.free_run(pose, step + APPROACH_STOP_M);
                let forward_m = (free - APPROACH_STOP_M).min(step);
                if left > 0 && forward_m >= APPROACH_MIN_STEP_M {
                    let after = pose.moved_to(pose.ahead(forward_m));
                    steps.push(ExpertStep {
                        pose_before: pose,
                        forward_m,
                        turn_rad: 0.0,
                        pose_after: after,
                    });
                    pose = after;
                    approach = Some(left - 1);
                    continue;
                }
                // Close enough (or it went on too long): on to somewhere new.
                approach = None;
                route = self.new_route(pose, rng);
                goals.push(route.goal());
                committed = None;
                since_progress = 0;
            }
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
            let mut off = route.track(pose, step);
            if off > MAX_OFF_PATH_M {
                route = self.replan(pose, route.goal_cell, rng);
                off = 0.0;
            }
            if route.progress > before {
                since_progress = 0;
            } else {
                since_progress += 1;
            }
            let desired = committed.unwrap_or_else(|| self.heading_along(&route, pose));
            let error = wrap_angle(desired - pose.heading);
            let mut turn_rad = 0.0;
            let bends = route
                .direction(BEND_LOOKAHEAD_M)
                .is_none_or(|d| wrap_angle(d - pose.heading).abs() > turn / 2.0);
            let due = !self.settings.straight_runs || committed.is_some() || bends || off > DRIFT_M;
            if error.abs() > turn / 2.0 && due {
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
                (step, pose.moved_to(pose.ahead(step)))
            } else {
                (0.0, pose.turned(turn_rad))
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
            approaches,
        })
    }

    /// Whether a forward step from `pose` along `heading` keeps the disc (plus safety) free.
    fn forward_is_free(&self, pose: Pose, heading: f32) -> bool {
        let step = self.settings.step_m;
        let to = (pose.x + step * heading.cos(), pose.y + step * heading.sin());
        self.building
            .segment_is_free((pose.x, pose.y), to, self.settings.radius_m + STEP_SAFETY_M)
    }

    /// How far the walker can go straight ahead, up to `most` metres, with the disc (plus
    /// safety) free: to a centimetre, by bisection on [`Building::segment_is_free`].
    fn free_run(&self, pose: Pose, most: f32) -> f32 {
        let r = self.settings.radius_m + STEP_SAFETY_M;
        let along = |d: f32| {
            (
                pose.x + d * pose.heading.cos(),
                pose.y + d * pose.heading.sin(),
            )
        };
        if self
            .building
            .segment_is_free((pose.x, pose.y), along(most), r)
        {
            return most;
        }
        let (mut lo, mut hi) = (0.0f32, most);
        while hi - lo > 0.01 {
            let mid = 0.5 * (lo + hi);
            if self
                .building
                .segment_is_free((pose.x, pose.y), along(mid), r)
            {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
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
        // Check sight every few points: the path is smooth and the check is the cost here.
        let stride = ((SIGHT_STRIDE_M / route.spacing).round() as usize).max(1);
        while k + 1 < route.path.len() {
            k = (k + stride).min(route.path.len() - 1);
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
        let cell = route.spacing;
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

    /// The free planning cell nearest the pose (the pose's own cell when it is free).
    fn cell_near(&self, pose: Pose) -> (i64, i64) {
        let g = &self.plan;
        let (i, j) = g.cell_of(pose.x, pose.y);
        if g.is_free(i, j) {
            return (i, j);
        }
        let reach = ((self.settings.clearance_m + 0.3) / g.cell_m()).ceil() as i64 + 2;
        let mut best = ((i, j), f32::INFINITY);
        for dj in -reach..=reach {
            for di in -reach..=reach {
                if g.is_free(i + di, j + dj) {
                    let (x, y) = g.centre_of(i + di, j + dj);
                    let d = (x - pose.x).hypot(y - pose.y);
                    if d < best.1 {
                        best = ((i + di, j + dj), d);
                    }
                }
            }
        }
        best.0
    }

    /// The planner's search buffers (a panic elsewhere leaves them reusable: every search
    /// resets what the last one touched).
    fn scratch(&self) -> MutexGuard<'_, Scratch> {
        self.scratch.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A route from `pose` to a new goal whose path is at least `min_goal_m` long and not a
    /// straight line (longer than the crow flies, or far); the best of a few tries otherwise.
    /// Goals are drawn from the free space within a few times `min_goal_m` of the pose, which
    /// keeps the search local on a big floor.
    fn new_route(&self, pose: Pose, rng: &mut ChaCha8Rng) -> Route {
        let g = &self.plan;
        let min_goal = self.settings.min_goal_m;
        let limit = GOAL_COST_FACTOR * min_goal.max(1.0);
        let start = self.cell_near(pose);
        let mut scratch = self.scratch();
        let Scratch { search, far } = &mut *scratch;
        search.run(&[start], limit, None);
        let field = search.field();
        let values = field.values();
        // Costs are at least path lengths, so a cheaper cell is surely nearer than min_goal.
        far.clear();
        far.extend(
            search
                .settled()
                .iter()
                .filter(|&&k| values[k as usize] >= min_goal),
        );
        let w = g.width();
        let cell_at = |k: u32| ((k as usize % w) as i64, (k as usize / w) as i64);
        let mut best: Option<(f32, (i64, i64))> = None;
        let mut backwards: Option<Route> = None;
        for _ in 0..if far.is_empty() { 0 } else { GOAL_TRIES } {
            let cell = cell_at(far[rng.random_range(0..far.len())]);
            let goal = g.centre_of(cell.0, cell.1);
            let length = path_length(field, g, cell);
            let crow = (goal.0 - pose.x).hypot(goal.1 - pose.y);
            let winding = length >= 1.15 * crow || crow >= 2.0 * min_goal;
            if length >= min_goal && winding {
                // With straight runs, a walker goes on to somewhere ahead rather than turning
                // round on the spot (a U-turn is 5 to 9 turns in place).
                let route = Route::from_field(field, g, cell);
                let onward = route
                    .direction(BEND_LOOKAHEAD_M)
                    .is_none_or(|d| wrap_angle(d - pose.heading).abs() <= ONWARD_RAD);
                if onward || !self.settings.straight_runs {
                    return route;
                }
                backwards.get_or_insert(route);
                continue;
            }
            let score = length.min(min_goal) + if winding { 1.0 } else { 0.0 };
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, cell));
            }
        }
        if let Some(route) = backwards {
            return route;
        }
        // A small floor: the farthest place there is.
        let cell = best
            .map(|(_, c)| c)
            .or_else(|| {
                search
                    .settled()
                    .iter()
                    .map(|&k| (k, values[k as usize]))
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(k, _)| cell_at(k))
            })
            .unwrap_or(start);
        Route::from_field(field, g, cell)
    }

    /// A fresh route from `pose` to the same goal (after straying from the path).
    fn replan(&self, pose: Pose, goal: (i64, i64), rng: &mut ChaCha8Rng) -> Route {
        // The goal was within the limit from a place this close by; twice the limit is plenty.
        // The search stops as soon as it reaches the goal.
        let limit = 2.0 * GOAL_COST_FACTOR * self.settings.min_goal_m.max(1.0);
        let start = self.cell_near(pose);
        let route = {
            let mut scratch = self.scratch();
            let field = scratch.search.run(&[start], limit, Some(goal));
            field
                .distance(goal.0, goal.1)
                .is_finite()
                .then(|| Route::from_field(field, &self.plan, goal))
        };
        route.unwrap_or_else(|| self.new_route(pose, rng))
    }
}

/// Path length skipped between line-of-sight checks along the path, metres.
const SIGHT_STRIDE_M: f32 = 0.2;
/// Farther than this from its path, the expert plans again.
const MAX_OFF_PATH_M: f32 = 1.0;
/// With straight runs: how much path ahead gives its direction, and how far off the path the
/// expert may drift before it turns back towards it, metres.
const BEND_LOOKAHEAD_M: f32 = 1.5;
const DRIFT_M: f32 = 0.6;
/// With straight runs: a new goal's path starts within this of the heading, when one does.
const ONWARD_RAD: f32 = std::f32::consts::FRAC_PI_2;

/// A planned path (cell centres from the start to the goal) and how far along it the expert is.
struct Route {
    path: Vec<(f32, f32)>,
    goal_cell: (i64, i64),
    progress: usize,
    /// Side of the planning cells, metres (consecutive points are this far apart or √2 that).
    spacing: f32,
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
            spacing: grid.cell_m(),
        }
    }

    fn goal(&self) -> (f32, f32) {
        self.path[self.path.len() - 1]
    }

    /// The path point nearest `p` in a window ahead of the progress, and its distance.
    fn nearest_ahead(&self, p: (f32, f32), step: f32) -> (usize, f32) {
        // About 2·step + 1.5 m of path.
        let window = ((2.0 * step + 1.5) / self.spacing) as usize + 1;
        let end = (self.progress + window).min(self.path.len());
        (self.progress..end)
            .map(|k| (k, (self.path[k].0 - p.0).hypot(self.path[k].1 - p.1)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((self.progress, f32::INFINITY))
    }

    /// The path's own heading from the progress point to `ahead_m` further on (none at the end).
    fn direction(&self, ahead_m: f32) -> Option<f32> {
        let k = (self.progress + (ahead_m / self.spacing) as usize).min(self.path.len() - 1);
        let (a, b) = (self.path[self.progress], self.path[k]);
        (k > self.progress).then(|| (b.1 - a.1).atan2(b.0 - a.0))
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

/// The planning grid over `grid` (same origin, cells PLAN_CELLS times larger, one more where
/// the size does not divide) and its wall cost. A planning cell is free if every building cell
/// in it has `needed` metres of room, and it costs what its costliest building cell costs; only
/// the largest 4-connected component stays free.
fn planning_grid(grid: &OccupancyGrid, room: &[f32], needed: f32) -> (OccupancyGrid, Vec<f32>) {
    let n = PLAN_CELLS;
    let (w, h) = (grid.width(), grid.height());
    let (pw, ph) = (w.div_ceil(n), h.div_ceil(n));
    let mut plan = OccupancyGrid::new(
        pw,
        ph,
        grid.cell_m() * n as f32,
        grid.origin(),
        grid.regions().to_vec(),
    );
    let mut cost = vec![1.0f32; pw * ph];
    for pj in 0..ph {
        for pi in 0..pw {
            let mut free = (pi + 1) * n <= w && (pj + 1) * n <= h;
            let mut least = f32::INFINITY;
            for j in pj * n..((pj + 1) * n).min(h) {
                for i in pi * n..((pi + 1) * n).min(w) {
                    let r = room[grid.index(i, j)];
                    free &= r >= needed;
                    least = least.min(r);
                }
            }
            plan.set_free(pi, pj, free);
            if least.is_finite() {
                cost[pj * pw + pi] = 1.0
                    + WALL_COST
                        * ((PREFERRED_CLEARANCE_M - least) / PREFERRED_CLEARANCE_M).max(0.0);
            }
        }
    }
    plan.keep_largest_component();
    (plan, cost)
}

/// How an expert walk turns: the fraction of its moves that are turns, and of its turns that
/// come straight back (a turn, forward moves, then a turn the other way: a zigzag).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TurnStats {
    pub moves: usize,
    pub turn_fraction: f32,
    pub turn_back_fraction: f32,
}

pub fn turn_stats<'s>(walks: impl IntoIterator<Item = &'s [ExpertStep]>) -> TurnStats {
    let (mut moves, mut turns, mut pairs, mut back) = (0usize, 0usize, 0usize, 0usize);
    for steps in walks {
        moves += steps.len();
        let mut last_turn: Option<(f32, bool)> = None; // (sign, forward moves since)
        for s in steps {
            if s.turn_rad == 0.0 {
                if let Some((_, fwd)) = last_turn.as_mut() {
                    *fwd = true;
                }
                continue;
            }
            turns += 1;
            if let Some((sign, true)) = last_turn {
                pairs += 1;
                back += usize::from(sign != s.turn_rad.signum());
            }
            last_turn = Some((s.turn_rad.signum(), false));
        }
    }
    TurnStats {
        moves,
        turn_fraction: turns as f32 / moves.max(1) as f32,
        turn_back_fraction: back as f32 / pairs.max(1) as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    /// Regions (rooms, corridors, doors) with a free cell on the inflated building grid's
    /// largest component, and those with a building cell in a free planning cell.
    fn regions_reached(building: &Building, settings: &ExpertSettings) -> [BTreeSet<u16>; 2] {
        let grid = &building.grid;
        let room = clearance(grid);
        let needed = settings.radius_m + settings.clearance_m + grid.cell_m();
        let mut inflated = grid.clone();
        for (k, &r) in room.iter().enumerate() {
            if r < needed {
                inflated.set_free(k % grid.width(), k / grid.width(), false);
            }
        }
        inflated.keep_largest_component();
        let (plan, _) = planning_grid(grid, &room, needed);
        let mut fine = BTreeSet::new();
        let mut coarse = BTreeSet::new();
        for j in 0..grid.height() as i64 {
            for i in 0..grid.width() as i64 {
                if inflated.is_free(i, j) {
                    fine.insert(grid.region_at(i, j));
                }
                if plan.is_free(i / PLAN_CELLS as i64, j / PLAN_CELLS as i64) {
                    coarse.insert(grid.region_at(i, j));
                }
            }
        }
        [fine, coarse]
    }

    #[test]
    fn straight_runs_turn_less_and_zigzag_less() {
        let building = crate::splits::building("val").unwrap();
        let stats = |straight: bool| {
            let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(5);
            let walks: Vec<Vec<ExpertStep>> = (0..20)
                .map(|_| {
                    let mut settings = ExpertSettings::sample_video(0.18, &mut rng);
                    settings.straight_runs = straight;
                    walk(&building, &settings, 40, &mut rng).unwrap()
                })
                .collect();
            turn_stats(walks.iter().map(|w| w.as_slice()))
        };
        let (zigzag, straight) = (stats(false), stats(true));
        eprintln!("without straight runs {zigzag:?}; with {straight:?}");
        assert!(
            straight.turn_fraction < zigzag.turn_fraction,
            "{straight:?} vs {zigzag:?}"
        );
        assert!(straight.turn_back_fraction < zigzag.turn_back_fraction);
    }

    #[test]
    fn recovery_walks_start_facing_an_obstacle_and_turn_away_without_colliding() {
        let building = crate::splits::building("val").unwrap();
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(11);
        let (mut opened_with_turns, mut facing) = (0, 0);
        for _ in 0..20 {
            let mut settings = ExpertSettings::sample_video(0.18, &mut rng);
            settings.recovery_rate = 1.0;
            let planner = ExpertPlanner::new(&building, &settings).unwrap();
            let w = planner.walk(20, &mut rng).unwrap();
            let first = &w.steps[0];
            // The start faces what a step ahead would come too close to, so it turns first.
            facing +=
                usize::from(!planner.forward_is_free(first.pose_before, first.pose_before.heading));
            opened_with_turns += usize::from(first.turn_rad != 0.0 && first.forward_m == 0.0);
            for s in &w.steps {
                if s.forward_m > 0.0 {
                    let (from, to) = (
                        (s.pose_before.x, s.pose_before.y),
                        (s.pose_after.x, s.pose_after.y),
                    );
                    assert!(building.segment_is_free(from, to, 0.18), "{s:?}");
                }
            }
        }
        assert_eq!((facing, opened_with_turns), (20, 20));
    }

    #[test]
    fn approaches_come_close_and_never_collide() {
        let building = crate::splits::building("val").unwrap();
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
        let (mut approaches, mut close, mut plain_close) = (0, 0, 0);
        for k in 0..20 {
            let mut settings = ExpertSettings::sample_video(0.18, &mut rng);
            settings.approach_rate = if k % 2 == 0 { 0.05 } else { 0.0 };
            let planner = ExpertPlanner::new(&building, &settings).unwrap();
            let w = planner.walk(60, &mut rng).unwrap();
            approaches += w.approaches;
            for s in &w.steps {
                if s.forward_m > 0.0 {
                    let to = (s.pose_after.x, s.pose_after.y);
                    let from = (s.pose_before.x, s.pose_before.y);
                    assert!(building.segment_is_free(from, to, 0.18), "{s:?}");
                }
                // Facing something within half a metre of a robot's 0.4 m step.
                let ahead = s.pose_after.ahead(0.9);
                let blocked = !building.segment_is_free(
                    (s.pose_after.x, s.pose_after.y),
                    (ahead.x, ahead.y),
                    0.18,
                );
                match (blocked, settings.approach_rate > 0.0) {
                    (true, true) => close += 1,
                    (true, false) => plain_close += 1,
                    _ => {}
                }
            }
        }
        eprintln!(
            "{approaches} approaches; views facing a bump: {close} with, {plain_close} without"
        );
        assert!(approaches >= 10, "{approaches} approaches");
        assert!(close >= approaches && close > 2 * plain_close.max(1));
    }

    #[test]
    fn planning_grid_reaches_every_place_the_building_grid_does() {
        // Every named building with the dataset's robot: no room or door is lost.
        let settings = ExpertSettings::new(0.6, 30.0, 0.18);
        for split in crate::splits::SPLITS {
            for name in crate::splits::buildings_in(split).unwrap() {
                let b = crate::splits::building(&name).unwrap();
                let [fine, coarse] = regions_reached(&b, &settings);
                let lost: Vec<_> = fine.difference(&coarse).collect();
                assert!(lost.is_empty(), "{name}: regions {lost:?} lost");
                assert!(fine.len() > 40, "{name}: {} regions", fine.len());
            }
        }
    }
}
