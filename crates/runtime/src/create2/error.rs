//! Why the Create 2 driver gave up; each reason maps to a [`crate::hal::ErrorKind`] so the
//! control loop knows it must stop.

use super::parser::ParserStats;
use crate::hal::ErrorKind;

#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    #[error("cannot open {port}: {source}")]
    Open {
        port: String,
        source: std::io::Error,
    },
    #[error("{port}: link lost while {during}: {source}")]
    Io {
        port: String,
        during: &'static str,
        source: std::io::Error,
    },
    #[error("{port}: no valid sensor frame for {waited_ms} ms while {during} ({stats}); check the cable, the baud rate (115200) and that the robot is awake")]
    NoFrames {
        port: String,
        during: &'static str,
        waited_ms: u64,
        stats: StatsLine,
    },
    #[error("{port}: the robot did not enter Safe mode (it reports {mode}); is it on the charger, a wheel dropped or a cliff sensed?")]
    NotSafe { port: String, mode: String },
    #[error("{port}: a wheel is dropped (robot lifted?); refusing to drive")]
    WheelDrop { port: String },
    #[error("{port}: {action} not done after {limit_s:.1} s ({progress}); wheels stuck?")]
    Stuck {
        port: String,
        action: &'static str,
        limit_s: f64,
        progress: String,
    },
    #[error("{port}: reconnect failed after {attempts} attempts: {last}")]
    ReconnectFailed {
        port: String,
        attempts: u32,
        last: Box<DriverError>,
    },
    #[error("interrupted; wheels stopped")]
    Interrupted,
    #[error("bad command: {0}")]
    Command(#[from] super::opcode::CommandError),
}

/// Parser counters, printed in one line inside error messages.
#[derive(Clone, Copy, Debug, Default)]
pub struct StatsLine(pub ParserStats);

impl std::fmt::Display for StatsLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self.0;
        write!(
            f,
            "{} good frames, {} bad checksums, {} bad lengths, {} bad layouts, {} stray bytes",
            s.frames, s.bad_checksum, s.bad_length, s.bad_layout, s.skipped_bytes
        )
    }
}

impl crate::hal::Error for DriverError {
    fn kind(&self) -> ErrorKind {
        match self {
            DriverError::Open { .. } | DriverError::Io { .. } => ErrorKind::Disconnected,
            DriverError::NoFrames { .. } | DriverError::Stuck { .. } => ErrorKind::Timeout,
            DriverError::NotSafe { .. } | DriverError::WheelDrop { .. } => ErrorKind::Safety,
            DriverError::ReconnectFailed { last, .. } => last.kind(),
            DriverError::Interrupted | DriverError::Command(_) => ErrorKind::Other,
        }
    }
}
