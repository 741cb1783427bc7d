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
    #[error("{port}: no valid sensor frame for {waited_ms} ms while {during} ({stats}); check the cable, the baud rate (115200) and that the robot is awake (after five minutes in Passive it sleeps: press Clean once to wake it)")]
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
    #[error(
        "{port}: {action} not done after {limit_s:.1} s ({progress}; parser: {stats}); {hint}"
    )]
    Stuck {
        port: String,
        action: &'static str,
        limit_s: f64,
        progress: String,
        /// Boxed: the error stays small enough to return by value everywhere.
        stats: Box<StatsLine>,
        /// What the counters suggest: a damaged link, or the wheels.
        hint: &'static str,
    },
    #[error("{port}: a cliff sensed on {ticks} actions in a row (limit {limit}); wheels stopped, refusing to back off blind")]
    Cliff {
        port: String,
        ticks: u32,
        limit: u32,
    },
    #[error("{port}: reconnect failed after {attempts} attempts: {last}")]
    ReconnectFailed {
        port: String,
        attempts: u32,
        last: Box<DriverError>,
    },
    #[error("interrupted; wheels stopped")]
    Interrupted,
    #[error("{port}: the robot's Clean button was pressed; wheels stopped")]
    StopButton { port: String },
    #[error("bad command: {0}")]
    Command(#[from] super::opcode::CommandError),
}

/// Parser counters, printed in one line inside error messages.
#[derive(Clone, Copy, Debug, Default)]
pub struct StatsLine(pub ParserStats);

impl std::fmt::Display for StatsLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl crate::hal::Error for DriverError {
    fn kind(&self) -> ErrorKind {
        match self {
            DriverError::Open { .. } | DriverError::Io { .. } => ErrorKind::Disconnected,
            DriverError::NoFrames { .. } | DriverError::Stuck { .. } => ErrorKind::Timeout,
            DriverError::NotSafe { .. }
            | DriverError::WheelDrop { .. }
            | DriverError::Cliff { .. } => ErrorKind::Safety,
            DriverError::StopButton { .. } => ErrorKind::Stopped,
            DriverError::ReconnectFailed { last, .. } => last.kind(),
            DriverError::Interrupted | DriverError::Command(_) => ErrorKind::Other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stuck_move_shows_the_link_counters_in_words() {
        let stats = ParserStats {
            frames: 40,
            bad_checksum: 7,
            bad_length: 2,
            bad_layout: 0,
            skipped_bytes: 310,
        };
        let e = DriverError::Stuck {
            port: "/dev/ttyUSB0".into(),
            action: "forward step",
            limit_s: 10.0,
            progress: "120 of 400 mm of wheel travel".into(),
            stats: Box::new(StatsLine(stats)),
            hint: "frames were damaged or lost during the move: check the cable and the baud rate",
        };
        let text = e.to_string();
        for part in [
            "/dev/ttyUSB0",
            "40 good frames",
            "7 bad checksums",
            "310 stray bytes",
        ] {
            assert!(text.contains(part), "{text}");
        }
        assert!(!text.contains('{') && !text.contains("Some("), "{text}");
    }
}
