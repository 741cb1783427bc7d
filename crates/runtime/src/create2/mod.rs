//! The iRobot Create 2 over its serial Open Interface. The emulator that stands in for one
//! offline is in the simulation crate (`vmsr_sim::emulator`).
//!
//! - [`opcode`]: commands, encoded for the robot and decoded by the emulator;
//! - [`packet`]: the sensor packet table and raw values;
//! - [`parser`]: the checksummed stream parser with resync;
//! - [`odometry`]: pose from wheel encoders, wrap-safe;
//! - [`link`]: the byte link (serial port, pty) behind small traits;
//! - [`motion`]: speed ramps for discrete moves;
//! - [`driver`]: the driver, a [`crate::hal::Base`];

pub mod driver;
pub mod error;
pub mod link;
pub mod motion;
pub mod odometry;
pub mod opcode;
pub mod packet;
pub mod parser;

pub use driver::{
    stop_robot, Create2, DriverSettings, DriverStats, CLIFF_LIMIT, STREAM_BAUD, STREAM_IDS,
};
pub use error::DriverError;
pub use link::{Connector, Link, SerialConnector};
pub use odometry::{Geometry, Odometry};
pub use opcode::{Command, CommandDecoder, CommandError, Decoded};
pub use packet::{OiMode, SensorValues};
pub use parser::{encode_frame, ParserStats, StreamParser};
