//! The run log: one JSON object per step (JSON lines), readable by a person and parseable by
//! tools. It carries only deterministic fields (step, nominal time, decisions, outcomes,
//! poses), so the same seed gives the same bytes; wall-clock latencies go elsewhere. A robot's
//! lines also carry its driver's events and battery, where it reported them.

use crate::action::Action;
use crate::hal::Outcome;
use crate::pose::Pose;
use crate::telemetry::{BaseEvent, Battery, EventCounts};
use serde::{Deserialize, Serialize};
use std::io::Write;

/// One step as written (borrowed, so writing allocates nothing).
#[derive(Debug, Serialize)]
pub struct StepRecord<'a> {
    pub step: u32,
    /// Seconds: nominal (step × tick period) in the simulator, wall clock on a robot.
    pub time_s: f64,
    pub z: usize,
    /// True where z was drawn and h reset at this step.
    pub new_subroutine: bool,
    /// α's softmax where it ran this step, else null (in a goal run: μ's).
    pub affordance_probs: Option<&'a [f32]>,
    pub action_probs: [f32; Action::COUNT],
    pub action: Action,
    pub outcome: Outcome,
    /// Pose after the action, where the base knows it.
    pub pose: Option<Pose>,
    /// Goal runs only: the goal vector the executor saw (distance m, angle rad). Left out of
    /// exploration logs, so they keep their bytes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal: Option<[f32; 2]>,
    /// What the base's driver did on its own during the step (a stall, a reconnect, ...), one
    /// name per time; left out where nothing happened (always, in the simulator).
    #[serde(skip_serializing_if = "EventCounts::is_empty")]
    pub events: EventCounts,
    /// The battery after the step, where the base reads one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub battery: Option<Battery>,
}

/// One step as read back by tools and tests.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct StepEntry {
    pub step: u32,
    pub time_s: f64,
    pub z: usize,
    pub new_subroutine: bool,
    pub affordance_probs: Option<Vec<f32>>,
    pub action_probs: [f32; Action::COUNT],
    pub action: Action,
    pub outcome: Outcome,
    pub pose: Option<Pose>,
    #[serde(default)]
    pub goal: Option<[f32; 2]>,
    #[serde(default)]
    pub events: Vec<BaseEvent>,
    #[serde(default)]
    pub battery: Option<Battery>,
}

/// Writes step records as JSON lines to any writer (a file, a buffer, `io::sink()`).
pub struct RunLog<W: Write> {
    out: W,
}

impl<W: Write> RunLog<W> {
    pub fn new(out: W) -> RunLog<W> {
        RunLog { out }
    }

    /// Writes one line and flushes it: `tail -f run.jsonl` follows a run as it goes, and a
    /// process that dies mid-run leaves every step it took in the log.
    pub fn record(&mut self, record: &StepRecord<'_>) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.out, record)?;
        self.out.write_all(b"\n")?;
        self.out.flush()
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}

/// Why a run log line could not be read.
#[derive(Debug, thiserror::Error)]
#[error("run log line {line}: {message}")]
pub struct ParseLogError {
    pub line: usize,
    pub message: String,
}

/// Parses a whole JSON-lines run log (blank lines are skipped).
pub fn parse(text: &str) -> Result<Vec<StepEntry>, ParseLogError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| ParseLogError {
                line: i + 1,
                message: e.to_string(),
            })
        })
        .collect()
}

/// A log as a run left it: the steps of its complete lines, and the number of the line a run
/// killed mid-write cut short at the end, if it did.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadLog {
    pub entries: Vec<StepEntry>,
    pub cut_line: Option<usize>,
}

/// As [`parse`], but a last line with no newline that does not parse is set aside as cut
/// short (the log is flushed a line at a time, so only the last can be); a bad line
/// anywhere else is still an error.
pub fn parse_complete(text: &str) -> Result<ReadLog, ParseLogError> {
    let (body, tail) = match text.rfind('\n') {
        Some(end) => text.split_at(end + 1),
        None => ("", text),
    };
    let mut entries = parse(body)?;
    let mut cut_line = None;
    if !tail.trim().is_empty() {
        let line = body.lines().count() + 1;
        match serde_json::from_str(tail) {
            Ok(entry) => entries.push(entry),
            Err(_) => cut_line = Some(line),
        }
    }
    Ok(ReadLog { entries, cut_line })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Step 0: a first subroutine, stay, with `outcome`; nothing else known.
    fn plain(outcome: Outcome) -> StepRecord<'static> {
        StepRecord {
            step: 0,
            time_s: 0.0,
            z: 0,
            new_subroutine: true,
            affordance_probs: None,
            action_probs: [0.25; 4],
            action: Action::Stay,
            outcome,
            pose: None,
            goal: None,
            events: EventCounts::default(),
            battery: None,
        }
    }

    #[test]
    fn record_round_trips_as_one_line() {
        let mut log = RunLog::new(Vec::new());
        let probs = [0.25f32, 0.75];
        log.record(&StepRecord {
            step: 3,
            time_s: 3.0,
            z: 1,
            new_subroutine: true,
            affordance_probs: Some(&probs),
            action_probs: [0.1, 0.2, 0.3, 0.4],
            action: Action::Forward,
            outcome: Outcome::Collided,
            pose: Some(Pose::new(1.0, 2.0, 0.5)),
            goal: None,
            events: EventCounts::default(),
            battery: None,
        })
        .unwrap();
        let text = String::from_utf8(log.into_inner()).unwrap();
        assert_eq!(text.lines().count(), 1);
        assert!(text.contains("\"action\":\"forward\""), "{text}");
        for key in ["goal", "events", "battery"] {
            assert!(
                !text.contains(key),
                "no {key} field where none is known: {text}"
            );
        }
        let entries = parse(&text).unwrap();
        assert_eq!(entries[0].outcome, Outcome::Collided);
        assert_eq!(entries[0].affordance_probs, Some(vec![0.25, 0.75]));
        assert_eq!(parse("{\"step\":1}").unwrap_err().line, 1);
    }

    #[test]
    fn a_line_cut_short_at_the_end_is_set_aside_and_one_inside_is_an_error() {
        let mut log = RunLog::new(Vec::new());
        let record = plain(Outcome::Stayed);
        log.record(&record).unwrap();
        log.record(&StepRecord { step: 1, ..record }).unwrap();
        let text = String::from_utf8(log.into_inner()).unwrap();
        let whole = parse_complete(&text).unwrap();
        assert_eq!((whole.entries.len(), whole.cut_line), (2, None));
        let cut = &text[..text.len() - 10];
        let read = parse_complete(cut).unwrap();
        assert_eq!((read.entries.len(), read.cut_line), (1, Some(2)));
        // Complete but for its newline: a whole step.
        let read = parse_complete(text.trim_end()).unwrap();
        assert_eq!((read.entries.len(), read.cut_line), (2, None));
        let inside = format!("{}\n{text}", &text[..20]);
        assert_eq!(parse_complete(&inside).unwrap_err().line, 1);
        assert_eq!(parse_complete("").unwrap().entries.len(), 0);
    }

    #[test]
    fn a_robot_step_carries_its_events_and_battery() {
        let mut events = EventCounts::default();
        events.set(BaseEvent::Reconnect, 1);
        let mut log = RunLog::new(Vec::new());
        log.record(&StepRecord {
            time_s: 1.5,
            action: Action::Left,
            events,
            battery: Some(Battery::new(2000, 2696, Some(16_000))),
            ..plain(Outcome::Turned)
        })
        .unwrap();
        let text = String::from_utf8(log.into_inner()).unwrap();
        assert!(text.contains(r#""events":["reconnect"]"#), "{text}");
        let entry = &parse(&text).unwrap()[0];
        assert_eq!(entry.events, vec![BaseEvent::Reconnect]);
        assert_eq!(entry.battery.unwrap().percent, Some(74.2));
    }

    #[test]
    fn each_record_reaches_the_writer_at_once() {
        let mut log = RunLog::new(std::io::BufWriter::new(Vec::new()));
        let record = plain(Outcome::Moved);
        log.record(&record).unwrap();
        // Nothing waits in the buffer: a reader of the file sees the line now.
        assert_eq!(log.out.buffer().len(), 0);
        assert_eq!(log.out.get_ref().iter().filter(|&&b| b == b'\n').count(), 1);
    }
}
