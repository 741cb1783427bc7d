//! vmsr-sim: the laboratory around the runtime. Everything here runs offline, never on the
//! robot:
//! - the world: procedural office floors ([`building`], [`furniture`], [`splits`]), the simulated robot
//!   ([`robot`]), the expert navigator ([`expert`]), top-down pictures ([`topdown`]);
//! - the camera: a first-person raycaster ([`render`]) behind the runtime's `Camera` trait
//!   ([`camera`]), and other looks for it ([`style`]: domain randomisation);
//! - [`emulator`]: a byte-level Create 2 on a pseudo-terminal whose wheels move the simulated
//!   robot (hardware in the loop);
//! - [`dataset`]: interaction and walks datasets for the training tools, and [`npy`], the
//!   checked `.npy` reader for arrays we did not write;
//! - [`tasks`]: goal tasks, their scoring and the vector environment;
//! - [`eval`]: the exploration protocol of Table 1 and the goal-task evaluation.

pub mod bench;
pub mod building;
pub mod camera;
pub mod dataset;
pub mod emulator;
pub mod error;
pub mod eval;
pub mod expert;
pub mod furniture;
pub mod npy;
pub mod render;
pub mod robot;
pub mod splits;
pub mod style;
pub mod tasks;
pub mod topdown;

pub use building::FloorSize;
pub use error::SimError;
pub use robot::{random_free_pose, PoseHandle, SimRobot};
pub use vmsr_runtime::map::{
    rosmap, Building, GeodesicField, OccupancyGrid, Region, RegionKind, CELL_M,
};
