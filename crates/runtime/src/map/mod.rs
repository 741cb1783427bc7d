//! What a robot needs of a map: the occupancy grid with its regions, buildings, ROS
//! `map_server` maps, and geodesic distance fields (so a goal on a map can be driven to).

pub mod building;
pub mod error;
pub mod geodesic;
pub mod grid;
pub mod rosmap;

pub use building::Building;
pub use error::MapError;
pub use geodesic::GeodesicField;
pub use grid::{OccupancyGrid, Region, RegionKind, CELL_M};

/// FNV-1a of a name: a seed stable across machines, Rust versions and runs.
pub fn name_seed(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}
