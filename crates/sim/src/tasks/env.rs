//! One goal-task environment: a robot, its camera and a task in one building.
//!
//! Frames are rendered straight into a buffer the caller provides (`H * W * 3` bytes,
//! row-major RGB), and the goal vector into a two-float slot, so a vector environment can lay
//! all of them out in one contiguous array without copying. Episodes come from the
//! environment's own seeded stream: the same seed gives the same episodes, frames and rewards.

use crate::render::{CameraModel, Renderer};
use crate::tasks::error::TaskError;
use crate::tasks::goal::{Episode, GoalSampler, Task};
use crate::tasks::scoring::{spl, RewardKind, Scoring, Verdict};
use crate::{Building, GeodesicField, SimRobot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use vmsr_runtime::action::Action;
use vmsr_runtime::config::RobotConfig;
use vmsr_runtime::hal::{Base, Outcome};
use vmsr_runtime::pose::Pose;

/// Seed offset of the robot's actuation noise, so it shares no draws with the episodes.
const ROBOT_SEED_OFFSET: u64 = 0x0b07_5eed;

/// Everything that defines an environment but the building and the seed.
#[derive(Clone, Debug)]
pub struct GoalEnvConfig {
    pub task: Task,
    pub reward: RewardKind,
    pub scoring: Scoring,
    /// Steps per episode; `None` for the task's default (50 PointGoal, 100 AreaGoal).
    pub budget: Option<u32>,
    pub robot: RobotConfig,
    pub camera: CameraModel,
}

impl GoalEnvConfig {
    /// The paper's robot (0.4 m steps, 30° turns, 0.18 m disc, no noise) and camera (1.2 m,
    /// −15°, 60°) at 80 x 60, dense reward, paper scoring.
    pub fn new(task: Task) -> GoalEnvConfig {
        GoalEnvConfig {
            task,
            reward: RewardKind::Dense,
            scoring: Scoring::Paper,
            budget: None,
            robot: RobotConfig {
                radius_m: 0.18,
                step_m: 0.40,
                turn_deg: 30.0,
                noise: 0.0,
            },
            camera: CameraModel {
                height_m: 1.2,
                pitch_deg: -15.0,
                hfov_deg: 60.0,
                width: 80,
                height: 60,
            },
        }
    }

    /// The step budget in force.
    pub fn budget(&self) -> u32 {
        self.budget.unwrap_or(self.task.default_budget())
    }

    /// Bytes of one frame.
    pub fn frame_len(&self) -> usize {
        self.camera.width as usize * self.camera.height as usize * 3
    }

    /// Checks the numbers an environment needs; the message names the setting.
    pub fn validate(&self) -> Result<(), TaskError> {
        let bad = |key, value: String, expected| {
            Err(TaskError::Setting {
                key,
                value,
                expected,
            })
        };
        if self.budget == Some(0) || self.budget.is_some_and(|b| b > 100_000) {
            return bad(
                "budget",
                self.budget.map_or_else(String::new, |b| b.to_string()),
                "1..=100000 steps",
            );
        }
        let r = &self.robot;
        if !(r.step_m > 0.0 && r.step_m <= 2.0) {
            return bad("robot.step_m", r.step_m.to_string(), "0 < step <= 2 m");
        }
        if !(r.radius_m > 0.0 && r.radius_m <= 1.0) {
            return bad(
                "robot.radius_m",
                r.radius_m.to_string(),
                "0 < radius <= 1 m",
            );
        }
        if !(r.turn_deg > 0.0 && r.turn_deg <= 180.0) {
            return bad(
                "robot.turn_deg",
                r.turn_deg.to_string(),
                "0 < turn <= 180 degrees",
            );
        }
        if !(r.noise >= 0.0 && r.noise <= 0.5) {
            return bad("robot.noise", r.noise.to_string(), "0..=0.5");
        }
        self.camera.validate()?;
        Ok(())
    }
}

/// How an episode went (so far, or in the end).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct EpisodeInfo {
    pub success: bool,
    /// Success weighted by path length; 0 until the episode succeeds.
    pub spl: f32,
    pub steps: u32,
    /// Forward steps blocked by a wall.
    pub collisions: u32,
    /// Geodesic distance from the start to the goal, metres.
    pub geodesic_start: f32,
    /// Length of the path travelled, metres.
    pub path_length: f32,
    /// Geodesic distance left to the goal, metres.
    pub distance_left: f32,
}

/// What one step returned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub reward: f32,
    pub done: bool,
    pub info: EpisodeInfo,
}

pub struct GoalEnv {
    config: GoalEnvConfig,
    budget: u32,
    renderer: Renderer,
    sampler: GoalSampler,
    robot: SimRobot,
    rng: ChaCha8Rng,
    episode: Episode,
    info: EpisodeInfo,
    /// Robot's collision counter at the episode's start (it counts across episodes).
    collisions_before: u64,
    point_radius_m: f32,
    done: bool,
}

impl GoalEnv {
    /// An environment over `building` whose episodes are drawn from `seed`. Call
    /// [`reset`](Self::reset) before the first step.
    pub fn new(
        building: Arc<Building>,
        config: GoalEnvConfig,
        seed: u64,
    ) -> Result<GoalEnv, TaskError> {
        config.validate()?;
        let renderer = Renderer::new(Arc::clone(&building), config.camera)?;
        GoalEnv::with_parts(building, config, seed, renderer, None)
    }

    /// As [`new`](Self::new), sharing a renderer's scene and an AreaGoal field (a vector
    /// environment computes both once). `config` must already be valid.
    pub(crate) fn with_parts(
        building: Arc<Building>,
        config: GoalEnvConfig,
        seed: u64,
        renderer: Renderer,
        area_field: Option<Arc<GeodesicField>>,
    ) -> Result<GoalEnv, TaskError> {
        let sampler = GoalSampler::new(
            config.task,
            Arc::clone(&building),
            config.robot.radius_m,
            config.robot.step_m,
            area_field,
        )?;
        let robot = SimRobot::new(
            Arc::clone(&building),
            &config.robot,
            Pose::default(),
            seed.wrapping_add(ROBOT_SEED_OFFSET),
        );
        Ok(GoalEnv {
            budget: config.budget(),
            point_radius_m: config.scoring.point_radius_m(config.robot.step_m),
            config,
            renderer,
            sampler,
            robot,
            rng: ChaCha8Rng::seed_from_u64(seed),
            episode: Episode {
                start: Pose::default(),
                goal: None,
                geodesic_start: 0.0,
            },
            info: blank_info(0.0),
            collisions_before: 0,
            done: true,
        })
    }

    /// Restarts the episode stream (and the robot's noise) from `seed`.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.robot = SimRobot::new(
            Arc::clone(self.robot.building()),
            &self.config.robot,
            Pose::default(),
            seed.wrapping_add(ROBOT_SEED_OFFSET),
        );
        self.collisions_before = 0;
        self.done = true;
    }

    /// Starts the next episode of the stream and writes its first frame and goal vector.
    pub fn reset(&mut self, frame: &mut [u8], goal: &mut [f32]) -> Result<(), TaskError> {
        check_goal(goal)?;
        check_frame(frame, self.config.frame_len())?;
        self.episode = self.sampler.sample(&mut self.rng)?;
        self.robot.set_pose(self.episode.start);
        self.collisions_before = self.robot.collisions();
        self.info = blank_info(self.episode.geodesic_start);
        self.done = false;
        self.observe(frame, goal)
    }

    /// Executes `action`, then writes the new frame and goal vector. An error once the
    /// episode is over: a vector environment resets on `done`, a single one needs `reset`.
    pub fn step(
        &mut self,
        action: Action,
        frame: &mut [u8],
        goal: &mut [f32],
    ) -> Result<Step, TaskError> {
        if self.done {
            return Err(TaskError::EpisodeOver);
        }
        check_goal(goal)?;
        check_frame(frame, self.config.frame_len())?;
        let before = self.robot.current_pose();
        let Ok(outcome) = self.robot.execute(action);
        let after = self.robot.current_pose();
        if outcome == Outcome::Moved {
            self.info.path_length += before.distance(&after);
        }
        let distance = self.sampler.distance(after.x, after.y);
        let progress = self.info.distance_left - distance;
        self.info.distance_left = distance;
        self.info.steps += 1;
        self.info.collisions = (self.robot.collisions() - self.collisions_before) as u32;
        let (verdict, reward) = match self.config.task {
            // No goal to reach or stop at, no reward but the learner's own: only the budget
            // ends it.
            Task::Explore => {
                let done = self.info.steps >= self.budget;
                let verdict = Verdict {
                    done,
                    success: false,
                };
                (verdict, 0.0)
            }
            _ => {
                let verdict = self.config.scoring.judge(
                    action,
                    self.at_goal(&after),
                    self.info.steps,
                    self.budget,
                );
                (
                    verdict,
                    self.config.reward.reward(progress, verdict.success),
                )
            }
        };
        self.info.success = verdict.success;
        self.info.spl = spl(
            verdict.success,
            self.info.geodesic_start,
            self.info.path_length,
        );
        self.done = verdict.done;
        self.observe(frame, goal)?;
        Ok(Step {
            reward,
            done: verdict.done,
            info: self.info,
        })
    }

    /// The robot is where the task counts as reached (PointGoal: within the rule's radius of
    /// the goal point; AreaGoal: inside a region of the kind).
    fn at_goal(&self, pose: &Pose) -> bool {
        match (self.config.task, self.episode.goal) {
            (Task::PointGoal, Some((gx, gy))) => {
                (pose.x - gx).hypot(pose.y - gy) <= self.point_radius_m
            }
            (Task::AreaGoal(kind), _) => self
                .robot
                .building()
                .region_at_point(pose.x, pose.y)
                .is_some_and(|r| r.kind == kind),
            _ => false,
        }
    }

    fn observe(&self, frame: &mut [u8], goal: &mut [f32]) -> Result<(), TaskError> {
        let pose = self.robot.current_pose();
        self.renderer.render_into(&pose, frame)?;
        goal.copy_from_slice(&self.episode.goal_vector(&pose));
        Ok(())
    }

    pub fn config(&self) -> &GoalEnvConfig {
        &self.config
    }

    pub fn building(&self) -> &Arc<Building> {
        self.robot.building()
    }

    /// The robot's true pose.
    pub fn pose(&self) -> Pose {
        self.robot.current_pose()
    }

    pub fn episode(&self) -> &Episode {
        &self.episode
    }

    /// The current episode so far.
    pub fn info(&self) -> EpisodeInfo {
        self.info
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Distance field of the current goal (for oracles and pictures; a PointGoal field is
    /// finite only within its current bound); none for Explore.
    pub fn field(&self) -> Option<&GeodesicField> {
        self.sampler.field()
    }

    /// Geodesic distance from (x, y) to the current goal, growing a bounded field if needed.
    pub fn distance_to_goal(&mut self, x: f32, y: f32) -> f32 {
        self.sampler.distance(x, y)
    }
}

fn blank_info(geodesic_start: f32) -> EpisodeInfo {
    EpisodeInfo {
        success: false,
        spl: 0.0,
        steps: 0,
        collisions: 0,
        geodesic_start,
        path_length: 0.0,
        distance_left: geodesic_start,
    }
}

fn check_frame(frame: &[u8], expected: usize) -> Result<(), TaskError> {
    if frame.len() == expected {
        Ok(())
    } else {
        Err(TaskError::Buffer {
            what: "frame",
            len: frame.len(),
            expected,
        })
    }
}

fn check_goal(goal: &[f32]) -> Result<(), TaskError> {
    if goal.len() == 2 {
        Ok(())
    } else {
        Err(TaskError::Buffer {
            what: "goal",
            len: goal.len(),
            expected: 2,
        })
    }
}
