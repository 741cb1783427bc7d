//! The built-in simulator: buildings, first-person camera, discrete robot, geodesics,
//! expert walks and datasets.
//!
//! The world side (`building`, `splits`, `rosmap`, `geodesic`, `robot`, `expert`, `topdown`)
//! knows nothing of pixels; `render` and `camera` draw it, `dataset` records it.

pub mod bench;
pub mod building;
pub mod camera;
pub mod dataset;
pub mod error;
pub mod expert;
pub mod geodesic;
pub mod grid;
pub mod render;
pub mod robot;
pub mod rosmap;
pub mod splits;
pub mod topdown;

pub use building::{Building, FloorSize};
pub use error::SimError;
pub use geodesic::GeodesicField;
pub use grid::{OccupancyGrid, Region, RegionKind, CELL_M};
pub use robot::{random_free_pose, PoseHandle, SimRobot};
