//! vmsr-runtime: what runs on the robot, and nothing else (Kumar, Gupta, Malik, CoRL 2019).
//!
//! Layers, each knowing only those below it (the simulator lives in another crate, which this
//! one cannot name):
//! - [`action`], [`pose`], [`hal`], [`telemetry`]: the discrete moves, poses, the hardware
//!   seam (`Camera`, `Base`, embedded-hal style) and what a base reports beside its moves;
//! - [`nets`]: ONNX loading and the model contract; [`ring`]: the hidden-state ring buffer;
//! - [`executor`]: the paper's executor (a chooser picks z every L steps, h reset, π steps);
//! - [`control`]: the loop over a camera, an agent and a base, with its run log;
//! - devices: [`create2`] (codec, parser, odometry, driver), [`camera`] (frame sources);
//! - [`map`]: occupancy grids, ROS maps and geodesics, for goals on a map;
//! - [`draw`]: pixels, discs and segments for the pictures a run leaves;
//! - [`config`]: the typed TOML config that picks the back end;
//! - [`input`]: bounded reads of the files we did not write; [`shards`]: the dataset folder
//!   format (manifest and `.npy` shards) that the laboratory and the robot's recorder write.

pub mod action;
pub mod camera;
pub mod config;
pub mod control;
pub mod create2;
pub mod draw;
pub mod executor;
pub mod hal;
pub mod input;
pub mod map;
#[cfg(feature = "mock")]
pub mod mock;
pub mod nets;
pub mod pose;
pub mod ring;
pub mod shards;
pub mod telemetry;

pub use action::Action;
pub use pose::Pose;
