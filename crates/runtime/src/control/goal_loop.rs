//! Driving to a goal: a point (PointGoal) or an area (AreaGoal), fixed in the pose estimate's
//! frame. Each tick the goal gives μ its vector from the base's current pose estimate
//! ((distance, angle) to a point; zeros for an area, as the AreaGoal policy was trained), the
//! goal agent steps on the frame and that vector, and the base moves, until the pose estimate
//! has reached the goal (success) or the budget is spent. Generic over `Camera` and `Base` like
//! the control loop it runs on; on any error the base is stopped before the error returns, and
//! a base without a pose estimate is an error, not a guess.

use super::run_log::RunLog;
use super::run_loop::EpisodeReport;
use super::run_loop::{ControlLoop, LoopError};
use crate::executor::GoalAgent;
use crate::hal::{Base, Camera};
use crate::map::GeodesicField;
use crate::pose::Pose;
use nalgebra::Point2;
use std::io::Write;
use std::sync::Arc;

/// What a drive aims at, in the pose estimate's frame.
pub trait Goal {
    /// The goal vector μ sees from `pose`.
    fn vector(&self, pose: &Pose) -> [f32; 2];
    /// Metres from `pose` to the goal (straight to a point; along the floor to an area).
    fn distance(&self, pose: &Pose) -> f32;
    /// Whether `pose` has reached the goal.
    fn reached(&self, pose: &Pose) -> bool;
    /// Steps before giving up.
    fn budget(&self) -> u32;
}

/// A point goal in the pose estimate's frame (metres) and when it counts as reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointGoal {
    pub x: f32,
    pub y: f32,
    /// Success within this distance (paper scoring: one forward step).
    pub radius_m: f32,
    /// Steps before giving up.
    pub budget: u32,
}

impl PointGoal {
    /// The goal `ahead` metres in front of `start` and `left` metres to its left.
    pub fn relative_to(start: &Pose, ahead: f32, left: f32, radius_m: f32, budget: u32) -> Self {
        let goal = start.to_world(Point2::new(ahead, left));
        PointGoal {
            x: goal.x,
            y: goal.y,
            radius_m,
            budget,
        }
    }

    /// Straight-line distance from `pose` to the goal.
    pub fn distance(&self, pose: &Pose) -> f32 {
        nalgebra::distance(&Point2::new(self.x, self.y), &pose.position())
    }

    /// The goal vector μ sees from `pose`.
    pub fn vector(&self, pose: &Pose) -> [f32; 2] {
        pose.goal_vector(Point2::new(self.x, self.y))
    }
}

impl Goal for PointGoal {
    fn vector(&self, pose: &Pose) -> [f32; 2] {
        PointGoal::vector(self, pose)
    }
    fn distance(&self, pose: &Pose) -> f32 {
        PointGoal::distance(self, pose)
    }
    /// Within the radius.
    fn reached(&self, pose: &Pose) -> bool {
        PointGoal::distance(self, pose) <= self.radius_m
    }
    fn budget(&self) -> u32 {
        self.budget
    }
}

/// An area goal: the cells where `field` is 0 (every free cell of the regions of one kind:
/// `Building::field_to`), reached once the pose estimate is on one of them.
#[derive(Clone, Debug)]
pub struct AreaGoal {
    pub field: Arc<GeodesicField>,
    pub budget: u32,
}

impl Goal for AreaGoal {
    /// Zeros: the AreaGoal policy finds the area from what it sees (paper §5.2).
    fn vector(&self, _pose: &Pose) -> [f32; 2] {
        [0.0, 0.0]
    }
    fn distance(&self, pose: &Pose) -> f32 {
        self.field.distance_at(pose.x, pose.y)
    }
    fn reached(&self, pose: &Pose) -> bool {
        self.distance(pose) <= 0.0
    }
    fn budget(&self) -> u32 {
        self.budget
    }
}

/// How a drive to a goal ended.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GoalReport {
    /// The goal reached (within a point's radius, inside an area), by the pose estimate,
    /// within the budget.
    pub success: bool,
    /// Distance left to the goal by the pose estimate at the end, metres.
    pub final_distance_m: f32,
    pub start: Pose,
    /// Steps, forwards, collisions and the track (start pose, then after every step).
    #[serde(flatten)]
    pub episode: EpisodeReport,
}

impl<C: Camera, B: Base> ControlLoop<C, B> {
    /// Drives `agent` to `goal` from a fresh episode, logging every tick. A robot already
    /// within the radius succeeds with no step taken.
    pub fn run_to_goal<G: Goal, W: Write>(
        &mut self,
        agent: &mut GoalAgent,
        goal: &G,
        log: &mut RunLog<W>,
    ) -> Result<GoalReport, LoopError<C::Error, B::Error>> {
        agent.reset();
        let Some(start) = self.base().pose() else {
            let _ = self.stop();
            return Err(LoopError::NoPose);
        };
        let budget = goal.budget();
        let mut report = GoalReport {
            success: goal.reached(&start),
            final_distance_m: goal.distance(&start),
            start,
            episode: EpisodeReport::starting_at(Some(start), budget),
        };
        let started = std::time::Instant::now();
        let mut pose = start;
        while !report.success && report.episode.steps < budget {
            if !self.may_step(started)? {
                report.episode.time_capped = true;
                break;
            }
            let before = self.telemetry();
            let vector = goal.vector(&pose);
            agent.set_goal(vector);
            let tick = self.tick(agent)?;
            let Some(after) = tick.pose else {
                let _ = self.stop();
                return Err(LoopError::NoPose);
            };
            pose = after;
            let d = tick.decision;
            let mut record = tick.record(
                report.episode.steps,
                self.log_time(report.episode.steps, started),
                agent.chooser_probs(),
                Some(vector),
            );
            self.annotate(&mut record, before);
            self.log_step(log, &record, budget)?;
            report.episode.record(d.action, tick.outcome, Some(pose));
            report.final_distance_m = goal.distance(&pose);
            report.success = goal.reached(&pose);
        }
        // Done either way: the wheels stay still until someone asks again.
        if let Err(e) = self.stop() {
            return Err(LoopError::Base(e));
        }
        log.flush().map_err(LoopError::Log)?;
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn relative_goal_is_ahead_and_to_the_left_of_the_start() {
        let start = Pose::new(1.0, 2.0, FRAC_PI_2);
        let g = PointGoal::relative_to(&start, 2.0, 1.0, 0.4, 50);
        // Facing +y: ahead is +y, left is -x.
        assert!(
            (g.x - 0.0).abs() < 1e-5 && (g.y - 4.0).abs() < 1e-5,
            "{g:?}"
        );
        let v = g.vector(&start);
        assert!((v[0] - 5f32.sqrt()).abs() < 1e-5);
        assert!(v[1] > 0.0, "the goal is to the left: {v:?}");
    }
}
