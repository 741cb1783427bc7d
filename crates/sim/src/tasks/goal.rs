//! The two goal tasks of the paper's RL experiments (after Anderson et al. 2018) and how their
//! episodes are drawn.
//!
//! PointGoal: a start and a goal cell whose geodesic distance is 10..=17 forward steps; the
//! agent is told the goal as (distance, angle) relative to its *current* pose, recomputed every
//! step. On the robot that vector comes from odometry (the goal is fixed in the odometry frame
//! at the episode's start and re-expressed in the robot frame each tick), so it drifts as
//! odometry drifts; in the simulator it is exact.
//!
//! AreaGoal: the goal is every cell of the regions of one kind (washrooms by default; the
//! generated buildings have two), the start is 10..=23 steps from the nearest, and the agent
//! is told nothing (a zero goal vector): it has to find the place from what it sees.
//!
//! Explore: no goal at all. A start anywhere the robot fits, a zero goal vector, no reward
//! (0 every step) and no success; the episode ends when its budget is spent. It is the world
//! of the skill-learning baselines (DIAYN, curiosity), whose rewards are their own.
//!
//! Geodesic fields, the costly part. AreaGoal's goal never changes, so one field over the whole
//! building is computed once and shared by every environment. PointGoal's goal changes every
//! episode, so each environment keeps one reusable bucket-queue search (`WeightedSearch`, which
//! resets only the cells it touched). The goal is drawn first and one search from it, bounded
//! at the farthest start (17 steps) plus [`FIELD_MARGIN_M`], both yields the start (a cell in
//! range) and is the episode's field: on the test floor about 2 ms, against 13 ms for the
//! bound "start distance + budget x step" and 50 ms unbounded. A robot that wanders beyond the
//! bound grows it (the search reruns with twice the bound), so every value read is exact and
//! still a pure function of the trajectory: the same seed gives the same rewards.

use crate::robot::random_free_pose;
use crate::tasks::error::TaskError;
use crate::{Building, GeodesicField, RegionKind};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f32::consts::PI;
use std::sync::Arc;
use vmsr_runtime::map::geodesic::WeightedSearch;
use vmsr_runtime::nets::GoalTask;
use vmsr_runtime::pose::Pose;

/// Geodesic slack beyond the farthest start that a PointGoal field covers at first, metres
/// (five 0.4 m steps: few policies stray further, and one that does grows the bound).
pub const FIELD_MARGIN_M: f32 = 2.0;
/// Poses drawn (AreaGoal starts, PointGoal goals) before an episode is given up.
const START_TRIES: usize = 500;
/// Steps of an Explore episode unless a budget is given: ten 10-step subroutines.
pub const EXPLORE_BUDGET: u32 = 100;
/// Start cells tried per PointGoal goal (a cell in range may not fit the robot's disc).
const START_PICKS: usize = 20;

/// Which task an environment poses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// Go to a point given relative to the robot.
    PointGoal,
    /// Go to the nearest region of a kind (paper: the washroom).
    AreaGoal(RegionKind),
    /// No goal: wander for the budget (rewards are the learner's own).
    Explore,
}

impl Task {
    /// Names [`Task::parse`] accepts.
    pub const NAMES: &'static str = "pointgoal, areagoal, explore";

    /// `pointgoal`, `areagoal` (the nearest washroom) or `explore`.
    pub fn parse(name: &str) -> Result<Task, TaskError> {
        match name {
            "pointgoal" => Ok(Task::PointGoal),
            "areagoal" => Ok(Task::AreaGoal(RegionKind::Washroom)),
            "explore" => Ok(Task::Explore),
            _ => Err(TaskError::UnknownName {
                what: "task",
                name: name.to_string(),
                known: Task::NAMES,
            }),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Task::PointGoal => "pointgoal",
            Task::AreaGoal(_) => "areagoal",
            Task::Explore => "explore",
        }
    }

    /// Geodesic distance of the start from the goal, in forward steps (paper, RL setup);
    /// Explore has no goal, so any start.
    pub fn start_steps(self) -> (u32, u32) {
        match self {
            Task::PointGoal => (10, 17),
            Task::AreaGoal(_) => (10, 23),
            Task::Explore => (0, u32::MAX),
        }
    }

    /// Default step budget (the contract's, [`GoalTask::default_budget`]; Explore:
    /// [`EXPLORE_BUDGET`]).
    pub fn default_budget(self) -> u32 {
        match self {
            Task::PointGoal => GoalTask::PointGoal.default_budget(),
            Task::AreaGoal(_) => GoalTask::AreaGoal.default_budget(),
            Task::Explore => EXPLORE_BUDGET,
        }
    }

    /// Whether the task tells the agent a goal vector (PointGoal; the others give zeros).
    pub fn has_goal(self) -> bool {
        matches!(self, Task::PointGoal)
    }
}

/// One episode's start and goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Episode {
    pub start: Pose,
    /// PointGoal's goal point (a free cell's centre); `None` for AreaGoal.
    pub goal: Option<(f32, f32)>,
    /// Geodesic distance from the start's cell to the goal, metres (SPL's `l`).
    pub geodesic_start: f32,
}

impl Episode {
    /// The goal as the agent sees it: (distance m, angle rad, counter-clockwise from the
    /// robot's heading) from `pose`; zeros for AreaGoal.
    pub fn goal_vector(&self, pose: &Pose) -> [f32; 2] {
        match self.goal {
            Some((x, y)) => pose.goal_vector(nalgebra::Point2::new(x, y)),
            None => [0.0, 0.0],
        }
    }
}

/// Where the goal's distance field comes from.
enum GoalField {
    /// AreaGoal: computed once for the building, shared by every environment.
    Shared(Arc<GeodesicField>),
    /// PointGoal: this environment's reusable search, bounded at `limit` metres.
    Bounded {
        search: Box<WeightedSearch>,
        goal_cell: (i64, i64),
        limit: f32,
    },
    /// Explore: no goal (every distance 0).
    None,
}

/// Draws episodes of one task in one building and answers "how far is the goal from here".
pub struct GoalSampler {
    task: Task,
    building: Arc<Building>,
    radius_m: f32,
    step_m: f32,
    field: GoalField,
}

/// Distance from every cell to the nearest cell of the regions of `kind`: the AreaGoal field,
/// to compute once per building and share.
pub fn area_field(building: &Building, kind: RegionKind) -> Result<Arc<GeodesicField>, TaskError> {
    building
        .field_to(kind)
        .map(Arc::new)
        .ok_or_else(|| TaskError::NoRegion {
            building: building.name.clone(),
            kind: format!("{kind:?}").to_lowercase(),
        })
}

impl GoalSampler {
    /// A sampler for `task`. AreaGoal uses `shared` if given (see [`area_field`]), else
    /// computes the field itself; PointGoal allocates its own search over the grid.
    pub fn new(
        task: Task,
        building: Arc<Building>,
        radius_m: f32,
        step_m: f32,
        shared: Option<Arc<GeodesicField>>,
    ) -> Result<GoalSampler, TaskError> {
        let field = match task {
            Task::AreaGoal(kind) => GoalField::Shared(match shared {
                Some(f) => f,
                None => area_field(&building, kind)?,
            }),
            Task::PointGoal => GoalField::Bounded {
                search: Box::new(WeightedSearch::new(&building.grid, &[])),
                goal_cell: (0, 0),
                limit: 0.0,
            },
            Task::Explore => GoalField::None,
        };
        Ok(GoalSampler {
            task,
            building,
            radius_m,
            step_m,
            field,
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// The distance field of the current episode's goal (for PointGoal, finite only within
    /// its current bound); none for Explore.
    pub fn field(&self) -> Option<&GeodesicField> {
        match &self.field {
            GoalField::Shared(f) => Some(f),
            GoalField::Bounded { search, .. } => Some(search.field()),
            GoalField::None => None,
        }
    }

    /// The start distance range in metres.
    fn range_m(&self) -> (f32, f32) {
        let (lo, hi) = self.task.start_steps();
        (lo as f32 * self.step_m, hi as f32 * self.step_m)
    }

    /// A new episode drawn from `rng`; its goal becomes the one [`distance`](Self::distance)
    /// measures.
    pub fn sample(&mut self, rng: &mut ChaCha8Rng) -> Result<Episode, TaskError> {
        let (lo, hi) = self.range_m();
        let building = Arc::clone(&self.building);
        let g = &building.grid;
        for _ in 0..START_TRIES {
            // AreaGoal and Explore: the start; PointGoal: the goal.
            let drawn = random_free_pose(&building, self.radius_m, rng)?;
            let drawn_cell = g.cell_of(drawn.x, drawn.y);
            match &mut self.field {
                GoalField::None => {
                    return Ok(Episode {
                        start: drawn,
                        goal: None,
                        geodesic_start: 0.0,
                    })
                }
                GoalField::Shared(field) => {
                    let d = field.distance(drawn_cell.0, drawn_cell.1);
                    if d >= lo && d <= hi {
                        return Ok(Episode {
                            start: drawn,
                            goal: None,
                            geodesic_start: d,
                        });
                    }
                }
                GoalField::Bounded {
                    search,
                    goal_cell,
                    limit,
                } => {
                    // The first free pose is the goal: one search from it, bounded at the
                    // range plus the margin, both picks the start and is the episode's field.
                    let cell = drawn_cell;
                    let (gx, gy) = g.centre_of(cell.0, cell.1);
                    if !building.disc_is_free(gx, gy, self.radius_m) {
                        continue;
                    }
                    *goal_cell = cell;
                    *limit = hi + FIELD_MARGIN_M;
                    search.run(&[cell], *limit, None);
                    let in_range: Vec<u32> = search
                        .settled()
                        .iter()
                        .copied()
                        .filter(|&k| {
                            let v = field_value(search.field(), k);
                            v >= lo && v <= hi
                        })
                        .collect();
                    if in_range.is_empty() {
                        continue;
                    }
                    let c = g.cell_m();
                    for _ in 0..START_PICKS {
                        let k = in_range[rng.random_range(0..in_range.len())] as usize;
                        let (i, j) = ((k % g.width()) as i64, (k / g.width()) as i64);
                        // Anywhere in the start cell, any heading.
                        let (ox, oy) = g.centre_of(i, j);
                        let x = ox + c * (rng.random::<f32>() - 0.5);
                        let y = oy + c * (rng.random::<f32>() - 0.5);
                        let heading = rng.random_range(-PI..PI);
                        if !building.disc_is_free(x, y, self.radius_m) {
                            continue;
                        }
                        return Ok(Episode {
                            start: Pose::new(x, y, heading),
                            goal: Some((gx, gy)),
                            geodesic_start: field_value(search.field(), k as u32),
                        });
                    }
                }
            }
        }
        Err(TaskError::NoEpisode {
            building: building.name.clone(),
            task: self.task.name(),
            range: format!("{lo:.2}..={hi:.2} m away"),
            tries: START_TRIES,
        })
    }

    /// Geodesic distance (metres) from the cell holding (x, y) to the current goal; infinite
    /// only where the goal cannot be reached at all. Grows a PointGoal field's bound when
    /// the point lies beyond it.
    pub fn distance(&mut self, x: f32, y: f32) -> f32 {
        let (i, j) = self.building.grid.cell_of(x, y);
        match &mut self.field {
            GoalField::None => 0.0,
            GoalField::Shared(field) => field.distance(i, j),
            GoalField::Bounded {
                search,
                goal_cell,
                limit,
            } => loop {
                let d = search.field().distance(i, j);
                if d.is_finite() || !self.building.grid.is_free(i, j) || !limit.is_finite() {
                    return d;
                }
                // Everything reachable has been settled once the search stopped short of its
                // bound (by more than a diagonal step): then the cell is simply unreachable.
                let reached_all = search
                    .settled()
                    .last()
                    .is_some_and(|&k| field_value(search.field(), k) < *limit - 0.1);
                *limit = if reached_all {
                    f32::INFINITY
                } else {
                    *limit * 2.0
                };
                search.run(&[*goal_cell], *limit, None);
            },
        }
    }
}

/// The value at a row-major cell index.
fn field_value(field: &GeodesicField, k: u32) -> f32 {
    field.values()[k as usize]
}
