//! One exploration episode of the agent in the simulator: a `SimRobot` and a `SimCamera`
//! sharing a pose, driven by the control loop, scored with the exploration metrics.
//! Used by `vmsr explore`, the closed-loop tests, and the Table 1 evaluation.

use super::metrics::ExplorationMetrics;
use crate::camera::SimCamera;
use crate::render::{RenderError, Renderer};
use crate::robot::random_free_pose;
use crate::{Building, SimError, SimRobot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::convert::Infallible;
use std::io::Write;
use std::sync::Arc;
use vmsr_runtime::config::Config;
use vmsr_runtime::control::{ControlLoop, EpisodeReport, LoopError, RunLog, NOMINAL_TICK_S};
use vmsr_runtime::executor::ExploreAgent;
use vmsr_runtime::pose::Pose;

/// Why a simulated episode could not run.
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    #[error("renderer: {0}")]
    Render(#[from] RenderError),
    #[error("control loop: {0}")]
    Loop(#[from] LoopError<Infallible, Infallible>),
}

/// ChaCha stream for start poses, so they do not share draws with the agent or the robot.
const START_STREAM: u64 = 1;
/// Seed offset for the robot's actuation noise.
const ROBOT_SEED_OFFSET: u64 = 0x5eed_0b07;

/// The start pose for `seed`: a uniformly random pose where the robot's disc fits, and a
/// random heading; an error where it fits nowhere.
pub fn start_pose(building: &Building, radius_m: f32, seed: u64) -> Result<Pose, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(START_STREAM);
    random_free_pose(building, radius_m, &mut rng)
}

/// An episode's start, counts and track.
#[derive(Clone, Debug)]
pub struct Rollout {
    pub start: Pose,
    pub report: EpisodeReport,
}

impl Rollout {
    /// The exploration metrics of this episode (two geodesic fields over the building: the
    /// costly part, so it is asked for, not done by every rollout).
    pub fn metrics(&self, building: &Building) -> ExplorationMetrics {
        ExplorationMetrics::compute(
            &building.grid,
            &self.report.poses,
            self.report.steps,
            self.report.forwards,
            self.report.forward_collisions,
            self.report.repeat_forward_collisions,
        )
    }
}

/// Runs `steps` ticks of `agent` from `start` in `building` (robot and camera from `config`),
/// logging to `log`. The robot's noise is seeded from `seed`; the agent keeps its own seed.
pub fn run_sim_episode<W: Write>(
    building: &Arc<Building>,
    config: &Config,
    agent: &mut ExploreAgent,
    start: Pose,
    seed: u64,
    steps: u32,
    log: &mut RunLog<W>,
) -> Result<Rollout, RolloutError> {
    let robot = SimRobot::new(
        Arc::clone(building),
        &config.robot,
        start,
        seed.wrapping_add(ROBOT_SEED_OFFSET),
    );
    let renderer = Renderer::for_config(Arc::clone(building), config)?;
    let camera = SimCamera::new(renderer, robot.pose_handle());
    let frame_size = (config.camera.width, config.camera.height);
    let mut control = ControlLoop::new(camera, robot, agent, frame_size, NOMINAL_TICK_S);
    let report = control.run_episode(agent, steps, log)?;
    Ok(Rollout { start, report })
}
