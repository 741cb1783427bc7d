//! Exit statuses of the commands that drive, in one place, so that a script or a service
//! manager can tell how a run ended (systemd: `SuccessExitStatus=6 130 143`,
//! `RestartPreventExitStatus=2 4 5`). A stop signal
//! (SIGINT, SIGTERM) does not end the process: it is recorded, the command stops the wheels,
//! leaves the robot in Passive and writes what it has, and the process exits 128 + the
//! signal's number, the status a shell reports for a process a signal ended.

use anyhow::Context;
use signal_hook::consts::signal::{SIGINT, SIGTERM};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use vmsr_runtime::hal::ErrorKind;

/// Done: every step run (`run`), the goal reached (`goto`), the lines printed (`probe`).
pub const SUCCESS: u8 = 0;
/// An error: a bad config or model, a camera or a link that failed.
pub const ERROR: u8 = 1;
/// Bad command-line usage (clap's own status).
pub const USAGE: u8 = 2;
/// `goto`: the step budget or the time cap (`--max-minutes`) ran out before the goal was
/// reached.
pub const BUDGET_SPENT: u8 = 3;
/// The robot's safety rules ended the run: a cliff on too many actions in a row, a wheel
/// drop, the robot not entering or not staying in Safe mode. Restarting does not help until
/// someone has looked at the robot.
pub const SAFETY_STOP: u8 = 4;
/// `run`, `goto`: the battery fell below `[create2] min_battery_percent`, so the run stopped
/// (wheels stopped, the robot left in Passive). Restarting does not help until it has been
/// charged.
pub const LOW_BATTERY: u8 = 5;
/// `run`, `goto`, `create2 drive`: someone pressed the robot's Clean button, its stop
/// button (wheels stopped, the robot left in Passive): as deliberate as a stop signal.
pub const STOP_BUTTON: u8 = 6;
/// Stopped by SIGINT (Ctrl-C): 128 + 2.
pub const SIGINT_STATUS: u8 = 128 + SIGINT as u8;
/// Stopped by SIGTERM (`systemctl stop`, `kill`): 128 + 15.
pub const SIGTERM_STATUS: u8 = 128 + SIGTERM as u8;

/// Every status and what it means, as `--help` and the README's "Exit statuses" say.
pub const STATUSES: [(u8, &str); 9] = [
    (
        SUCCESS,
        "done: every step run or the time cap (--max-minutes) reached (run), the goal \
         reached (goto), the lines printed (probe)",
    ),
    (
        ERROR,
        "an error: a bad config or model, a camera or a link that failed",
    ),
    (USAGE, "bad command-line usage"),
    (
        BUDGET_SPENT,
        "goto: the step budget or the time cap (--max-minutes) ran out before the goal was \
         reached",
    ),
    (
        SAFETY_STOP,
        "run, goto: a safety stop: a cliff on too many actions in a row, a wheel drop, or \
         the robot not entering or not staying in Safe mode (wheels stopped)",
    ),
    (
        LOW_BATTERY,
        "run, goto: the battery fell below [create2] min_battery_percent (wheels stopped, \
         the robot left in Passive; run writes its log and summary)",
    ),
    (
        STOP_BUTTON,
        "run, goto, create2 drive: the robot's Clean button was pressed (wheels stopped, the \
         robot left in Passive; run writes its log and summary)",
    ),
    (
        SIGINT_STATUS,
        "stopped by SIGINT (Ctrl-C): wheels stopped, the robot left in Passive, the run's \
         log and summary written",
    ),
    (
        SIGTERM_STATUS,
        "stopped by SIGTERM (systemctl stop): the same",
    ),
];

/// The `--help` text of the statuses (clap's `after_help`).
pub fn after_help() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let mut text = String::from("Exit status:\n");
        for (status, meaning) in STATUSES {
            text.push_str(&format!("  {status:<4} {meaning}\n"));
        }
        text
    })
}

/// The signals that stop a command.
const STOP_SIGNALS: [i32; 2] = [SIGINT, SIGTERM];

/// The number of the last stop signal that arrived, 0 for none: an atomic store is all a
/// signal handler may safely do.
static STOP_SIGNAL: AtomicUsize = AtomicUsize::new(0);

/// From now on SIGINT and SIGTERM no longer end the process: each is recorded for
/// [`stop_signal`], and the command stops at its next chance.
pub fn catch_stop_signals() -> anyhow::Result<()> {
    for signal in STOP_SIGNALS {
        signal_hook::flag::register_usize(signal, &STOP_SIGNAL, signal as usize)
            .with_context(|| format!("cannot install the {} handler", signal_name(signal)))?;
    }
    Ok(())
}

/// A stop signal also raises `flag` (the Create 2 driver's, which ends a move under way);
/// one that arrived before this call raises it now.
pub fn raise_on_stop(flag: Arc<AtomicBool>) -> anyhow::Result<()> {
    for signal in STOP_SIGNALS {
        signal_hook::flag::register(signal, Arc::clone(&flag))
            .with_context(|| format!("cannot install the {} handler", signal_name(signal)))?;
    }
    if stop_signal().is_some() {
        flag.store(true, Ordering::SeqCst);
    }
    Ok(())
}

/// The stop signal that arrived, if one did.
pub fn stop_signal() -> Option<i32> {
    match STOP_SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        n => i32::try_from(n).ok(),
    }
}

/// "SIGINT" or "SIGTERM" (another number as "signal N").
pub fn signal_name(signal: i32) -> String {
    match signal {
        SIGINT => "SIGINT".into(),
        SIGTERM => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// 128 + the signal's number, as a shell reports it.
pub fn signal_status(signal: i32) -> u8 {
    u8::try_from(128 + signal.clamp(0, 127)).unwrap_or(u8::MAX)
}

/// Why a drive ended before its steps were done or its goal reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cut {
    /// A stop signal arrived (whatever error it caused on the way: the driver's
    /// "interrupted", a move refused).
    Signal(i32),
    /// The robot's safety rules stopped it.
    Safety,
    /// The battery fell below the run's minimum.
    LowBattery,
    /// The robot's stop button was pressed.
    Button,
    /// Anything else: the camera, the link, the models, the log.
    Error,
}

impl Cut {
    /// How a drive that failed with an error of `kind` ended, `signal` being the stop signal
    /// that had arrived by then: a signal first (the operator asked), then the error's kind.
    pub fn classify(signal: Option<i32>, kind: ErrorKind) -> Cut {
        match (signal, kind) {
            (Some(signal), _) => Cut::Signal(signal),
            (None, ErrorKind::Safety) => Cut::Safety,
            (None, ErrorKind::Stopped) => Cut::Button,
            (None, _) => Cut::Error,
        }
    }

    /// The exit status.
    pub fn status(self) -> u8 {
        match self {
            Cut::Signal(signal) => signal_status(signal),
            Cut::Safety => SAFETY_STOP,
            Cut::LowBattery => LOW_BATTERY,
            Cut::Button => STOP_BUTTON,
            Cut::Error => ERROR,
        }
    }

    /// The run summary's words for it: `ended` ("signal", "safety stop", "low battery",
    /// "error") and, for a signal, its name.
    pub fn describe(self, summary: &mut serde_json::Value) {
        let (ended, signal) = match self {
            Cut::Signal(n) => ("signal", Some(signal_name(n))),
            Cut::Safety => ("safety stop", None),
            Cut::LowBattery => ("low battery", None),
            Cut::Button => ("stop button", None),
            Cut::Error => ("error", None),
        };
        summary["ended"] = ended.into();
        if let Some(name) = signal {
            summary["signal"] = name.into();
        }
        summary["exit_status"] = self.status().into();
    }
}

/// A drive that ended early: the message main prints and the status it exits with.
#[derive(Debug)]
pub struct Ended {
    pub cut: Cut,
    message: String,
}

impl Ended {
    /// A drive that failed with `error` of `kind`; `left` says how the robot was left (the
    /// wheels stopped, Passive). A stop signal that had arrived makes it a stop by that
    /// signal, a safety error a safety stop.
    pub fn of(kind: ErrorKind, error: &dyn std::fmt::Display, left: &str) -> Ended {
        Ended::with(Cut::classify(stop_signal(), kind), error, left)
    }

    /// As [`Ended::of`], with the cut already known.
    pub fn with(cut: Cut, error: &dyn std::fmt::Display, left: &str) -> Ended {
        let message = match cut {
            // The error is only the signal's echo ("interrupted", a refused move).
            Cut::Signal(n) => format!("interrupted by {} ({left})", signal_name(n)),
            Cut::Safety => format!("safety stop: {error} ({left})"),
            Cut::LowBattery => format!("low battery: {error} ({left})"),
            Cut::Button => format!("stopped at the robot: {error} ({left})"),
            Cut::Error => format!("{error} ({left})"),
        };
        Ended { cut, message }
    }

    pub fn status(&self) -> u8 {
        self.cut.status()
    }
}

impl std::fmt::Display for Ended {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Ended {}

/// The status for a command's error: an [`Ended`]'s own; else, after a stop signal, the
/// signal's (the operator asked to stop, and the command stopped); else [`ERROR`].
pub fn status_of(e: &anyhow::Error) -> u8 {
    status_after(e, stop_signal())
}

fn status_after(e: &anyhow::Error, signal: Option<i32>) -> u8 {
    match (ended(e), signal) {
        (Some(end), _) => end.status(),
        (None, Some(signal)) => signal_status(signal),
        (None, None) => ERROR,
    }
}

/// The [`Ended`] in an error's chain, if any.
pub fn ended(e: &anyhow::Error) -> Option<&Ended> {
    e.chain().find_map(|cause| cause.downcast_ref::<Ended>())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_statuses_are_the_ones_a_service_relies_on() {
        assert_eq!(
            (
                SUCCESS,
                ERROR,
                USAGE,
                BUDGET_SPENT,
                SAFETY_STOP,
                LOW_BATTERY,
                STOP_BUTTON
            ),
            (0, 1, 2, 3, 4, 5, 6)
        );
        assert_eq!(
            Cut::classify(None, ErrorKind::Stopped).status(),
            STOP_BUTTON
        );
        assert_eq!(Cut::LowBattery.status(), LOW_BATTERY);
        let mut summary = serde_json::json!({});
        Cut::LowBattery.describe(&mut summary);
        assert_eq!(summary["ended"], "low battery");
        assert_eq!(summary["exit_status"], 5);
        assert_eq!((SIGINT_STATUS, SIGTERM_STATUS), (130, 143));
        assert_eq!(signal_status(SIGINT), 130);
        assert_eq!(signal_status(SIGTERM), 143);
        let help = after_help();
        for (status, _) in STATUSES {
            assert!(help.contains(&format!("  {status} ")), "{help}");
        }
    }

    #[test]
    fn a_signal_wins_over_the_error_it_caused_then_safety_then_error() {
        for kind in [ErrorKind::Other, ErrorKind::Safety, ErrorKind::Timeout] {
            assert_eq!(Cut::classify(Some(SIGTERM), kind), Cut::Signal(SIGTERM));
            assert_eq!(Cut::classify(Some(SIGTERM), kind).status(), 143);
        }
        assert_eq!(Cut::classify(None, ErrorKind::Safety).status(), SAFETY_STOP);
        for kind in [
            ErrorKind::Other,
            ErrorKind::Timeout,
            ErrorKind::Disconnected,
            ErrorKind::Protocol,
        ] {
            assert_eq!(Cut::classify(None, kind).status(), ERROR);
        }
    }

    #[test]
    fn main_reads_the_status_through_context_and_after_a_signal() {
        let cliff = "/dev/ttyUSB0: a cliff sensed on 3 actions in a row";
        let safety = anyhow::Error::new(Ended::with(Cut::Safety, &cliff, "wheels stopped"))
            .context("vmsr run");
        assert_eq!(status_after(&safety, None), SAFETY_STOP);
        assert!(format!("{:#}", safety).contains("safety stop: /dev/ttyUSB0: a cliff"));
        let plain = anyhow::anyhow!("cannot open /dev/ttyUSB0");
        assert_eq!(status_after(&plain, None), ERROR);
        // An error on the way out after a stop signal still says the run was stopped.
        assert_eq!(status_after(&plain, Some(SIGINT)), SIGINT_STATUS);
        let stopped = anyhow::Error::new(Ended::with(
            Cut::Signal(SIGTERM),
            &"base: interrupted",
            "wheels stopped",
        ));
        assert_eq!(status_after(&stopped, None), SIGTERM_STATUS);
        assert_eq!(
            stopped.to_string(),
            "interrupted by SIGTERM (wheels stopped)"
        );
        let mut summary = serde_json::json!({});
        Cut::Signal(SIGINT).describe(&mut summary);
        assert_eq!(summary["ended"], "signal");
        assert_eq!(summary["signal"], "SIGINT");
        assert_eq!(summary["exit_status"], 130);
    }
}
