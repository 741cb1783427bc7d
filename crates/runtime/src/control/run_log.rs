//! The run log: one JSON object per step (JSON lines), readable by a person and parseable by
//! tools. It carries only deterministic fields (step, nominal time, decisions, outcomes,
//! poses), so the same seed gives the same bytes; wall-clock latencies go elsewhere.

use crate::action::Action;
use crate::hal::Outcome;
use crate::pose::Pose;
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

#[cfg(test)]
mod tests {
    use super::*;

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
        })
        .unwrap();
        let text = String::from_utf8(log.into_inner()).unwrap();
        assert_eq!(text.lines().count(), 1);
        assert!(text.contains("\"action\":\"forward\""), "{text}");
        assert!(
            !text.contains("goal"),
            "no goal field outside goal runs: {text}"
        );
        let entries = parse(&text).unwrap();
        assert_eq!(entries[0].outcome, Outcome::Collided);
        assert_eq!(entries[0].affordance_probs, Some(vec![0.25, 0.75]));
        assert_eq!(parse("{\"step\":1}").unwrap_err().line, 1);
    }

    #[test]
    fn each_record_reaches_the_writer_at_once() {
        let mut log = RunLog::new(std::io::BufWriter::new(Vec::new()));
        let record = StepRecord {
            step: 0,
            time_s: 0.0,
            z: 0,
            new_subroutine: true,
            affordance_probs: None,
            action_probs: [0.25; 4],
            action: Action::Stay,
            outcome: Outcome::Moved,
            pose: None,
            goal: None,
        };
        log.record(&record).unwrap();
        // Nothing waits in the buffer: a reader of the file sees the line now.
        assert_eq!(log.out.buffer().len(), 0);
        assert_eq!(log.out.get_ref().iter().filter(|&&b| b == b'\n').count(), 1);
    }
}
