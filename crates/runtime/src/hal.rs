//! The hardware seam: small traits the control loop is generic over (the embedded-hal pattern).
//!
//! The simulator, the Create 2 driver and the camera sources implement these; the loop never
//! names a concrete device. Every method is fallible with the device's own error type, and each
//! error reports an [`ErrorKind`] so generic code can decide to retry or stop without knowing
//! the device.

use crate::action::Action;
use crate::pose::Pose;
use crate::telemetry::Telemetry;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// What generic code needs to know about a device error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The link to the device is gone (hang-up, unplugged, process exited).
    Disconnected,
    /// Nothing arrived within the deadline (no sensor frame, no camera frame).
    Timeout,
    /// Bytes arrived but made no sense (bad checksum, bad length, bad image).
    Protocol,
    /// The device refused or stopped for safety (cliff, wheel drop, passive mode).
    Safety,
    /// Someone at the device asked it to stop (a robot's stop button): as deliberate as a
    /// stop signal, so nothing should start it again on its own.
    Stopped,
    /// Anything else.
    Other,
}

/// An error a device can report; `kind` tells generic code how to react.
pub trait Error: std::error::Error + Send + Sync + 'static {
    fn kind(&self) -> ErrorKind;
}

impl Error for std::convert::Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

/// Names a device's error type once, for all its capability traits.
pub trait ErrorType {
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// An RGB camera. `capture` fills a caller-owned frame so the loop allocates nothing per tick;
/// the camera may resize the frame to its own resolution.
pub trait Camera: ErrorType {
    fn capture(&mut self, frame: &mut image::RgbImage) -> Result<(), Self::Error>;

    /// A frame captured at or after `not_before` (the end of the last move), so no decision
    /// is made on a picture from before or during a move; a camera that cannot get one within
    /// its deadline reports a `Timeout`. The default suits cameras that capture on demand
    /// (a renderer, a folder replay): their frame is always taken now.
    fn capture_after(
        &mut self,
        frame: &mut image::RgbImage,
        not_before: Instant,
    ) -> Result<(), Self::Error> {
        let _ = not_before;
        self.capture(frame)
    }
}

impl<T: Camera + ?Sized> Camera for &mut T {
    fn capture(&mut self, frame: &mut image::RgbImage) -> Result<(), Self::Error> {
        T::capture(self, frame)
    }
    fn capture_after(
        &mut self,
        frame: &mut image::RgbImage,
        not_before: Instant,
    ) -> Result<(), Self::Error> {
        T::capture_after(self, frame, not_before)
    }
}

/// What happened when the base executed one discrete action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Stay: nothing moved.
    Stayed,
    /// A rotation completed.
    Turned,
    /// A forward step completed.
    Moved,
    /// A forward step was blocked by an obstacle (simulator: swept disc hit a wall).
    Collided,
    /// A bumper was hit (real robot or emulator); the base stopped and backed off.
    Bumper,
    /// A cliff or wheel drop was sensed; the base stopped.
    Cliff,
}

impl Outcome {
    /// True for every outcome the paper's metrics count as a collision.
    pub fn is_collision(self) -> bool {
        matches!(self, Outcome::Collided | Outcome::Bumper | Outcome::Cliff)
    }
}

/// A mobile base that executes discrete actions closed-loop and reports what happened.
pub trait Base: ErrorType {
    fn execute(&mut self, action: Action) -> Result<Outcome, Self::Error>;
    /// Best pose estimate (ground truth in the simulator, odometry on the robot), if any.
    fn pose(&self) -> Option<Pose>;
    /// Stops the wheels now. Called by the loop on any doubt.
    fn stop(&mut self) -> Result<(), Self::Error>;
    /// What the base's driver has reported so far: the events it handled on its own since it
    /// connected (counts that only grow) and its newest battery reading. The control loop
    /// reads it before and after every step (the step's events are the difference) and logs
    /// it, shows it and stops on a low battery. `None`, the default, is a base that reports
    /// nothing (the simulator): its run logs and summaries have no events and no battery.
    /// Called every step: it must not allocate.
    fn telemetry(&self) -> Option<Telemetry> {
        None
    }
    /// Sets the size of the moves that follow (a forward step, m; a turn, degrees), so that
    /// recorded interaction shows ψ more moves than the configured ones (`vmsr record
    /// interact --draw-moves`). `false`, the default: this base's moves are fixed.
    fn set_move_sizes(&mut self, step_m: f32, turn_deg: f32) -> bool {
        let _ = (step_m, turn_deg);
        false
    }
}

impl<T: Base + ?Sized> Base for &mut T {
    fn execute(&mut self, action: Action) -> Result<Outcome, Self::Error> {
        T::execute(self, action)
    }
    fn pose(&self) -> Option<Pose> {
        T::pose(self)
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        T::stop(self)
    }
    fn telemetry(&self) -> Option<Telemetry> {
        T::telemetry(self)
    }
    fn set_move_sizes(&mut self, step_m: f32, turn_deg: f32) -> bool {
        T::set_move_sizes(self, step_m, turn_deg)
    }
}

/// Monotonic time, behind a trait so that timeouts and watchdogs can be tested without waiting
/// (a driver takes its clock as a parameter; tests pass a manual one).
pub trait Clock {
    /// Time since a fixed, arbitrary origin.
    fn now(&self) -> Duration;
    /// Blocks the caller for `d` (a manual clock just moves on).
    fn sleep(&self, d: Duration);
}

/// The real monotonic clock.
#[derive(Clone, Copy, Debug)]
pub struct SystemClock {
    origin: Instant,
}

impl Default for SystemClock {
    fn default() -> Self {
        SystemClock {
            origin: Instant::now(),
        }
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }
    fn sleep(&self, d: Duration) {
        std::thread::sleep(d);
    }
}
