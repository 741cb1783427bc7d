//! The progress line of the commands that drive (`run`, `goto`): one line per step on standard
//! error, so a ten-minute run on a robot is never silent. On a terminal the line overwrites
//! itself; anywhere else (a file, a pipe, journald under systemd) every step is a line of its
//! own. Standard output keeps only the command's result.

use std::io::{IsTerminal, Write};
use vmsr_runtime::control::{Progress, StepRecord};
use vmsr_runtime::hal::Outcome;
use vmsr_runtime::pose::Pose;

/// Writes progress lines to standard error. Dropped, it ends a line left open on a terminal.
pub(crate) struct Printer {
    terminal: bool,
    /// A line was written in place and not ended yet.
    open: bool,
}

impl Printer {
    pub fn new() -> Printer {
        Printer {
            terminal: std::io::stderr().is_terminal(),
            open: false,
        }
    }

    /// Shows `line`: in place on a terminal, else as a line of its own. A standard error that
    /// cannot be written is no reason to stop a robot, so errors are dropped.
    pub fn show(&mut self, line: &str) {
        let mut err = std::io::stderr().lock();
        let _ = if self.terminal {
            self.open = true;
            // Back to the start of the line, the new text, then clear what is left of the old.
            write!(err, "\r{line}\x1b[K").and_then(|()| err.flush())
        } else {
            writeln!(err, "{line}")
        };
    }
}

impl Drop for Printer {
    fn drop(&mut self) {
        if self.open {
            let _ = writeln!(std::io::stderr());
        }
    }
}

/// The loop's progress callback: each step's line from [`step_line`], with `extra(record)`
/// after the pose (a goal's distance); none at all where `quiet`.
pub(crate) fn callback(
    quiet: bool,
    extra: impl Fn(&StepRecord<'_>) -> Option<String> + 'static,
) -> Option<Progress> {
    if quiet {
        return None;
    }
    let mut printer = Printer::new();
    Some(Box::new(move |record: &StepRecord<'_>, planned: u32| {
        printer.show(&step_line(record, planned, extra(record).as_deref()));
    }))
}

/// `step 12/408  z 2 new  forward  moved  pose 1.20 -0.40 30°  battery 87.1 %`, and the
/// driver's events of the step where there were any.
pub(crate) fn step_line(record: &StepRecord<'_>, planned: u32, extra: Option<&str>) -> String {
    let width = planned.to_string().len();
    let mut line = format!(
        "step {:>width$}/{planned}  z {} {}  {:<7}  {:<8}  {}",
        record.step + 1,
        record.z,
        if record.new_subroutine { "new" } else { "   " },
        record.action.name(),
        outcome_name(record.outcome),
        pose_text(record.pose.as_ref()),
    );
    if let Some(extra) = extra {
        line.push_str("  ");
        line.push_str(extra);
    }
    match record.battery.and_then(|b| b.percent) {
        Some(p) => line.push_str(&format!("  battery {p:.1} %")),
        None => line.push_str("  battery -"),
    }
    if !record.events.is_empty() {
        let events: Vec<String> = record
            .events
            .iter()
            .filter(|&(_, n)| n > 0)
            .map(|(e, n)| {
                if n == 1 {
                    e.to_string()
                } else {
                    format!("{e} x{n}")
                }
            })
            .collect();
        line.push_str("  events ");
        line.push_str(&events.join(", "));
    }
    line
}

/// What the base said it did, in the words the run log uses (a bumper: "bumped").
pub(crate) fn outcome_name(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Stayed => "stayed",
        Outcome::Turned => "turned",
        Outcome::Moved => "moved",
        Outcome::Collided => "collided",
        Outcome::Bumper => "bumped",
        Outcome::Cliff => "cliff",
    }
}

/// `pose 1.20 -0.40 30°` (metres, metres, degrees counter-clockwise), or `pose -`.
fn pose_text(pose: Option<&Pose>) -> String {
    match pose {
        Some(p) => format!("pose {:.2} {:.2} {:.0}°", p.x, p.y, p.heading.to_degrees()),
        None => "pose -".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vmsr_runtime::action::Action;
    use vmsr_runtime::telemetry::{BaseEvent, Battery, EventCounts};

    fn record() -> StepRecord<'static> {
        StepRecord {
            step: 11,
            time_s: 11.0,
            z: 2,
            new_subroutine: true,
            affordance_probs: None,
            action_probs: [0.25; 4],
            action: Action::Forward,
            outcome: Outcome::Bumper,
            pose: Some(Pose::new(1.2, -0.4, 30f32.to_radians())),
            goal: None,
            events: EventCounts::default(),
            battery: None,
        }
    }

    #[test]
    fn a_step_line_says_where_the_run_is() {
        let line = step_line(&record(), 408, None);
        assert_eq!(
            line,
            "step  12/408  z 2 new  forward  bumped    pose 1.20 -0.40 30°  battery -"
        );
        let mut r = record();
        r.new_subroutine = false;
        r.battery = Some(Battery::new(2000, 2696, Some(16_000)));
        r.events.set(BaseEvent::Stall, 1);
        r.events.set(BaseEvent::Reconnect, 2);
        let line = step_line(&r, 408, Some("goal 1.84 m"));
        assert!(line.contains("z 2      forward"), "{line}");
        assert!(
            line.ends_with("goal 1.84 m  battery 74.2 %  events stall, reconnect x2"),
            "{line}"
        );
    }
}
