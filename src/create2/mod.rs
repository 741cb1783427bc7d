//! The iRobot Create 2 over its serial Open Interface (see `shared/create2-oi.md`).
//!
//! - [`opcode`]: commands, encoded for the robot and decoded by the emulator;
//! - [`packet`]: the sensor packet table and raw values;
//! - [`parser`]: the checksummed stream parser with resync;
//! - [`odometry`]: pose from wheel encoders, wrap-safe.

pub mod odometry;
pub mod opcode;
pub mod packet;
pub mod parser;

pub use odometry::{Geometry, Odometry};
pub use opcode::{Command, CommandDecoder, CommandError, Decoded};
pub use packet::{OiMode, SensorValues};
pub use parser::{encode_frame, ParserStats, StreamParser};
