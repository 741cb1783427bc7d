//! The simulated robot: a disc that executes the four discrete actions in a building.
//!
//! A forward step whose swept disc would touch an occupied cell leaves the robot where it was
//! and reports [`Outcome::Collided`] (the paper's collision). A turn never collides. With
//! `noise > 0` each move is scaled by `1 + e`, `e` drawn from a normal with σ = `noise`,
//! truncated at ±2σ (rejection sampling), from the robot's own seeded generator.

use crate::error::SimError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::sync::{Arc, Mutex, PoisonError};
use vmsr_runtime::action::Action;
use vmsr_runtime::config::RobotConfig;
use vmsr_runtime::hal::{Base, ErrorType, Outcome};
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;

/// The robot's true pose, shared with whatever renders it (the camera). Cheap to clone, `Send`.
/// Read it with [`read_pose`]; a poisoned lock still holds a valid pose, so it is never fatal.
pub type PoseHandle = Arc<Mutex<Pose>>;

/// The pose behind a handle (never panics, even on a poisoned lock).
pub fn read_pose(handle: &PoseHandle) -> Pose {
    *handle.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Stores a pose behind a handle (never panics, even on a poisoned lock).
pub fn write_pose(handle: &PoseHandle, pose: Pose) {
    *handle.lock().unwrap_or_else(PoisonError::into_inner) = pose;
}

pub struct SimRobot {
    building: Arc<Building>,
    pose: PoseHandle,
    radius_m: f32,
    step_m: f32,
    turn_rad: f32,
    noise: f32,
    rng: ChaCha8Rng,
    collisions: u64,
}

impl SimRobot {
    /// A robot at `start` (not checked: use [`random_free_pose`] or [`SimRobot::is_pose_free`]).
    /// `seed` drives the actuation noise only.
    pub fn new(building: Arc<Building>, robot: &RobotConfig, start: Pose, seed: u64) -> SimRobot {
        SimRobot {
            building,
            pose: Arc::new(Mutex::new(start)),
            radius_m: robot.radius_m,
            step_m: robot.step_m,
            turn_rad: robot.turn_deg.to_radians(),
            noise: robot.noise.max(0.0),
            rng: ChaCha8Rng::seed_from_u64(seed),
            collisions: 0,
        }
    }

    pub fn pose_handle(&self) -> PoseHandle {
        Arc::clone(&self.pose)
    }

    pub fn set_pose(&mut self, p: Pose) {
        write_pose(&self.pose, Pose::new(p.x, p.y, p.heading));
    }

    pub fn current_pose(&self) -> Pose {
        read_pose(&self.pose)
    }

    pub fn building(&self) -> &Arc<Building> {
        &self.building
    }

    pub fn radius_m(&self) -> f32 {
        self.radius_m
    }

    /// Forward steps blocked so far.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// The robot's disc fits at `p`.
    pub fn is_pose_free(&self, p: Pose) -> bool {
        self.building.disc_is_free(p.x, p.y, self.radius_m)
    }

    /// `1 + e`, e ~ N(0, noise²) truncated at ±2·noise; exactly 1 without noise.
    fn noise_factor(&mut self) -> f32 {
        truncated_normal_factor(self.noise, &mut self.rng)
    }
}

/// `1 + e` with e ~ N(0, σ²) truncated at ±2σ by rejection; 1 when σ is 0 (draws nothing).
pub fn truncated_normal_factor(sigma: f32, rng: &mut impl Rng) -> f32 {
    if sigma <= 0.0 || !sigma.is_finite() {
        return 1.0;
    }
    let Ok(normal) = Normal::new(0.0f32, sigma) else {
        return 1.0;
    };
    loop {
        let e = normal.sample(rng);
        if e.abs() <= 2.0 * sigma {
            return 1.0 + e;
        }
    }
}

impl ErrorType for SimRobot {
    type Error = std::convert::Infallible;
}

impl Base for SimRobot {
    fn execute(&mut self, action: Action) -> Result<Outcome, Self::Error> {
        let p = self.current_pose();
        let outcome = match action {
            Action::Stay => Outcome::Stayed,
            Action::Left | Action::Right => {
                let sign = if action == Action::Left { 1.0 } else { -1.0 };
                let turn = sign * self.turn_rad * self.noise_factor();
                self.set_pose(p.turned(turn));
                Outcome::Turned
            }
            Action::Forward => {
                let d = self.step_m * self.noise_factor();
                let to = p.ahead(d);
                if self
                    .building
                    .segment_is_free((p.x, p.y), (to.x, to.y), self.radius_m)
                {
                    self.set_pose(p.moved_to(to));
                    Outcome::Moved
                } else {
                    self.collisions += 1;
                    Outcome::Collided
                }
            }
        };
        Ok(outcome)
    }

    fn pose(&self) -> Option<Pose> {
        Some(self.current_pose())
    }

    fn stop(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }

    fn set_move_sizes(&mut self, step_m: f32, turn_deg: f32) -> bool {
        self.step_m = step_m;
        self.turn_rad = turn_deg.to_radians();
        true
    }
}

/// Tries before [`random_free_pose`] gives up on uniform sampling and scans the grid.
const SAMPLE_TRIES: usize = 20_000;

/// A uniformly random pose whose disc of `radius` fits, with a uniform heading; an error
/// where the disc fits nowhere (never a pose it does not fit).
pub fn random_free_pose(
    building: &Building,
    radius: f32,
    rng: &mut impl Rng,
) -> Result<Pose, SimError> {
    let g = &building.grid;
    let (w, h) = (g.width(), g.height());
    if w == 0 || h == 0 {
        return Err(no_room(building, radius));
    }
    let c = g.cell_m();
    let (ox, oy) = g.origin();
    // Rejection sampling over the grid's area is uniform over the admissible positions.
    for _ in 0..SAMPLE_TRIES {
        let x = ox + rng.random_range(0.0..w as f32 * c);
        let y = oy + rng.random_range(0.0..h as f32 * c);
        if building.disc_is_free(x, y, radius) {
            return Ok(Pose::new(
                x,
                y,
                rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
            ));
        }
    }
    // Very little room: enumerate the cells whose centre fits and pick one.
    let fits: Vec<(i64, i64)> = building
        .free_cells()
        .into_iter()
        .filter(|&(i, j)| {
            let (x, y) = g.centre_of(i, j);
            building.disc_is_free(x, y, radius)
        })
        .collect();
    if fits.is_empty() {
        return Err(no_room(building, radius));
    }
    let (i, j) = fits[rng.random_range(0..fits.len())];
    let (x, y) = g.centre_of(i, j);
    Ok(Pose::new(
        x,
        y,
        rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
    ))
}

fn no_room(building: &Building, radius: f32) -> SimError {
    SimError::NotEnoughSpace {
        building: building.name.clone(),
        message: format!("no free place fits a robot disc of radius {radius} m"),
    }
}
