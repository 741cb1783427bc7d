//! A byte-level iRobot Create 2 emulator: the robot's Open Interface over a pseudo-terminal,
//! so the real driver (or any client, e.g. pycreate2) can be tested without a robot.
//!
//! - [`robot`]: the robot as a pure state machine (modes, commands, sensors, physics);
//! - [`faults`]: switches that break the link or the robot on purpose, from any thread;
//! - [`pty`]: the runner that serves the robot on a pseudo-terminal, and its thread handle.

pub mod faults;
pub mod pty;
pub mod robot;

pub use faults::{ByteFaultCounts, Faults};
pub use pty::{EmulatorError, EmulatorHandle, EmulatorOptions, EmulatorStats};
pub use robot::{EmulatedRobot, Hazards, RobotCounters};
