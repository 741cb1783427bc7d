//! vmsr: a runtime that drives a small robot with visuomotor subroutines learned from
//! egocentric video (Kumar, Gupta, Malik, CoRL 2019).
//!
//! Layers, each knowing only those below it:
//! - [`hal`]: the hardware seam (`Camera`, `Base`), implemented by [`sim`] (and the Create 2 driver);
//! - [`nets`]: ONNX loading and the model contract; [`ring`]: the hidden-state ring buffer;
//! - [`agent`]: the subroutine executor (affordance picks z every T steps, π steps);
//!   [`goal_agent`]: the goal executor (μ picks z from the view and the goal every L steps);
//! - [`control`]: the loop over a camera, an agent and a base, with its run log;
//! - [`eval`]: exploration metrics.

pub mod action;
pub mod agent;
pub mod camera;
pub mod config;
pub mod control;
pub mod create2;
pub mod eval;
pub mod goal_agent;
pub mod hal;
pub mod nets;
pub mod pose;
pub mod ring;
pub mod sim;
pub mod tasks;

pub use action::Action;
pub use pose::Pose;
