//! The control loop against mock devices: it captures, preprocesses (resizing a frame of
//! another size), steps the agent, executes on the base, logs every tick as JSON lines, counts
//! forwards and collisions, and stops the base when a device fails.

use image::RgbImage;
use std::path::Path;
use vmsr::agent::{Agent, AgentSettings};
use vmsr::config::{ActionMode, ZMode};
use vmsr::control::{run_log, ControlLoop, LoopError, RunLog};
use vmsr::hal::{self, Base, Camera, ErrorKind, ErrorType, Outcome};
use vmsr::nets::{Affordance, Subroutine};
use vmsr::{Action, Pose};

#[derive(Debug, thiserror::Error)]
#[error("mock device failed")]
struct MockError;

impl hal::Error for MockError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Disconnected
    }
}

/// A camera whose picture brightens every frame; fails after `fail_after` frames.
struct MockCamera {
    frames: u32,
    fail_after: u32,
}

impl ErrorType for MockCamera {
    type Error = MockError;
}

impl Camera for MockCamera {
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), MockError> {
        if self.frames >= self.fail_after {
            return Err(MockError);
        }
        self.frames += 1;
        let v = (self.frames * 13 % 256) as u8;
        for (i, p) in frame.pixels_mut().enumerate() {
            p.0 = [v, (i % 256) as u8, 255 - v];
        }
        Ok(())
    }
}

/// A base on a line: forward moves +1 m, but every third forward collides.
#[derive(Default)]
struct MockBase {
    x: f32,
    forwards: u32,
    executed: Vec<Action>,
    stops: u32,
}

impl ErrorType for MockBase {
    type Error = MockError;
}

impl Base for MockBase {
    fn execute(&mut self, action: Action) -> Result<Outcome, MockError> {
        self.executed.push(action);
        Ok(match action {
            Action::Stay => Outcome::Stayed,
            Action::Left | Action::Right => Outcome::Turned,
            Action::Forward => {
                self.forwards += 1;
                if self.forwards.is_multiple_of(3) {
                    Outcome::Collided
                } else {
                    self.x += 1.0;
                    Outcome::Moved
                }
            }
        })
    }
    fn pose(&self) -> Option<Pose> {
        Some(Pose::new(self.x, 0.0, 0.0))
    }
    fn stop(&mut self) -> Result<(), MockError> {
        self.stops += 1;
        Ok(())
    }
}

fn agent(seed: u64) -> Agent {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny");
    let aff = Affordance::load(&dir.join("affordance.onnx"), 1).unwrap();
    let sub = Subroutine::load(&dir.join("subroutine.onnx"), 1, vmsr::agent::MAX_HIDDEN).unwrap();
    let settings = AgentSettings {
        z: ZMode::Affordance,
        action: ActionMode::Sample,
        seed,
    };
    Agent::new(aff, sub, settings).unwrap()
}

/// Runs `steps` ticks with a 64x48 camera (the models take 32x24) and returns the log text.
fn episode(seed: u64, steps: u32) -> (String, vmsr::control::EpisodeReport, MockBase) {
    let mut agent = agent(seed);
    let camera = MockCamera {
        frames: 0,
        fail_after: u32::MAX,
    };
    let mut control = ControlLoop::new(camera, MockBase::default(), &agent, (64, 48), 1.0);
    let mut log = RunLog::new(Vec::new());
    let report = control.run_episode(&mut agent, steps, &mut log).unwrap();
    let (_, base) = control.into_parts();
    (String::from_utf8(log.into_inner()).unwrap(), report, base)
}

#[test]
fn logs_every_tick_and_counts_outcomes() {
    let (text, report, base) = episode(9, 25);
    let entries = run_log::parse(&text).unwrap();
    assert_eq!(entries.len(), 25);
    assert_eq!(report.steps, 25);
    assert_eq!(report.poses.len(), 26, "start pose plus one per step");
    for (i, e) in entries.iter().enumerate() {
        assert_eq!(e.step as usize, i);
        assert_eq!(
            e.action, base.executed[i],
            "the logged action is the executed one"
        );
        assert_eq!(e.new_subroutine, i % 3 == 0);
        assert_eq!(e.affordance_probs.is_some(), e.new_subroutine);
        assert_eq!(e.pose, Some(report.poses[i + 1]));
    }
    let forwards = base
        .executed
        .iter()
        .filter(|a| **a == Action::Forward)
        .count() as u32;
    assert_eq!(report.forwards, forwards);
    assert_eq!(report.collisions, forwards / 3);
    let logged_collisions = entries.iter().filter(|e| e.outcome.is_collision()).count() as u32;
    assert_eq!(logged_collisions, report.collisions);
}

#[test]
fn the_same_seed_gives_the_same_log_bytes() {
    let (a, _, _) = episode(4, 20);
    let (b, _, _) = episode(4, 20);
    let (c, _, _) = episode(5, 20);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn a_failing_camera_stops_the_base() {
    let mut agent = agent(0);
    let camera = MockCamera {
        frames: 0,
        fail_after: 4,
    };
    let mut control = ControlLoop::new(camera, MockBase::default(), &agent, (32, 24), 1.0);
    let mut log = RunLog::new(Vec::new());
    let e = control.run_episode(&mut agent, 10, &mut log).unwrap_err();
    assert!(matches!(e, LoopError::Camera(MockError)), "{e}");
    assert_eq!(control.base().executed.len(), 4);
    assert_eq!(control.base().stops, 1);
    let text = String::from_utf8(log.into_inner()).unwrap();
    assert_eq!(run_log::parse(&text).unwrap().len(), 4);
}
