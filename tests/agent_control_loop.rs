//! The control loop against mock devices: it captures, preprocesses (resizing a frame of
//! another size), steps the agent, executes on the base, logs every tick as JSON lines, counts
//! forwards and collisions, and stops the base when a device fails.

#[path = "support/tiny.rs"]
mod tiny;

use tiny::agent;
use vmsr_runtime::control::{run_log, ControlLoop, LoopError, RunLog, CAPTURE_RETRIES};
use vmsr_runtime::hal::{ErrorKind, Outcome};
use vmsr_runtime::mock::{obedient_outcome, CameraTx, MockBase, MockCamera, MockError};
use vmsr_runtime::Action;

/// The base on which every third forward step collides.
fn colliding_base() -> MockBase {
    MockBase::responding(|action, forwards| {
        Ok(if action == Action::Forward && forwards.is_multiple_of(3) {
            Outcome::Collided
        } else {
            obedient_outcome(action)
        })
    })
}

/// Runs `steps` ticks with a 64x48 camera (the models take 32x24) and returns the log text.
fn episode(seed: u64, steps: u32) -> (String, vmsr_runtime::control::EpisodeReport, MockBase) {
    let mut agent = agent(seed);
    let camera = MockCamera::changing();
    let mut control = ControlLoop::new(camera, colliding_base(), &agent, (64, 48), 1.0);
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
            e.action,
            base.executed()[i],
            "the logged action is the executed one"
        );
        assert_eq!(e.new_subroutine, i % 3 == 0);
        assert_eq!(e.affordance_probs.is_some(), e.new_subroutine);
        assert_eq!(e.pose, Some(report.poses[i + 1]));
    }
    let forwards = base
        .executed()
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
    let frames = (1..=4).map(CameraTx::Frame);
    let camera = MockCamera::new(frames.chain([CameraTx::Fail(ErrorKind::Disconnected)]));
    let mut control = ControlLoop::new(camera, colliding_base(), &agent, (32, 24), 1.0);
    let mut log = RunLog::new(Vec::new());
    let e = control.run_episode(&mut agent, 10, &mut log).unwrap_err();
    assert!(
        matches!(e, LoopError::Camera(MockError(ErrorKind::Disconnected))),
        "{e}"
    );
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert_eq!(control.base().executed().len(), 4);
    assert_eq!(control.base().stops(), 1);
    control.camera().done();
    let text = String::from_utf8(log.into_inner()).unwrap();
    assert_eq!(run_log::parse(&text).unwrap().len(), 4);
}

#[test]
fn a_late_frame_is_waited_for_with_the_wheels_stopped_and_a_dead_camera_is_not() {
    // Timeouts are retried (wheels stopped each time), up to CAPTURE_RETRIES in a row.
    let mut agent = agent(0);
    let timeout = CameraTx::Fail(ErrorKind::Timeout);
    let camera = MockCamera::new([
        CameraTx::Frame(1),
        timeout,
        CameraTx::Frame(2),
        timeout,
        timeout,
        CameraTx::Frame(3),
    ]);
    let mut control = ControlLoop::new(camera, MockBase::obedient(), &agent, (32, 24), 1.0);
    let report = control
        .run_episode(&mut agent, 3, &mut RunLog::new(std::io::sink()))
        .unwrap();
    assert_eq!(report.steps, 3);
    assert_eq!(control.base().stops(), 3, "one stop per timed-out capture");
    control.camera().done();
    // One timeout more than the retries: the run ends, as a timeout.
    let fails = [timeout; CAPTURE_RETRIES as usize + 1];
    let camera = MockCamera::new(fails);
    let mut control = ControlLoop::new(camera, MockBase::obedient(), &agent, (32, 24), 1.0);
    let e = control
        .run_episode(&mut agent, 3, &mut RunLog::new(std::io::sink()))
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(control.base().executed().is_empty());
    control.camera().done();
}

#[test]
fn a_base_error_stops_the_run_with_its_kind() {
    let mut agent = agent(2);
    let base = MockBase::responding(|_, _| Err(ErrorKind::Safety));
    let mut control = ControlLoop::new(MockCamera::changing(), base, &agent, (32, 24), 1.0);
    let e = control
        .run_episode(&mut agent, 5, &mut RunLog::new(std::io::sink()))
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Safety, "{e}");
    assert_eq!(control.base().executed().len(), 1);
    assert_eq!(control.base().stops(), 1, "stopped after the failed move");
}

/// A base whose every move asks the camera's writer for one frame mid-move and then takes a
/// while to finish, as a robot's turn does while the camera streams.
struct SlowBase {
    during_move: std::sync::mpsc::Sender<()>,
    moves: u32,
}

impl vmsr_runtime::hal::ErrorType for SlowBase {
    type Error = std::convert::Infallible;
}

impl vmsr_runtime::hal::Base for SlowBase {
    fn execute(&mut self, action: Action) -> Result<Outcome, Self::Error> {
        self.moves += 1;
        let _ = self.during_move.send(());
        std::thread::sleep(std::time::Duration::from_millis(40));
        Ok(obedient_outcome(action))
    }
    fn pose(&self) -> Option<vmsr_runtime::pose::Pose> {
        None
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

#[test]
fn a_frame_from_during_the_move_is_never_decided_on() {
    use std::io::Write;
    use vmsr_runtime::camera::{CameraError, RawRgbSource};
    let (reader, mut writer) = std::io::pipe().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    // One frame before the first tick, then one during each move, and none after a move.
    let producer = std::thread::spawn(move || {
        let frame = vec![90u8; 32 * 24 * 3];
        let _ = writer.write_all(&frame);
        while rx.recv().is_ok() {
            std::thread::sleep(std::time::Duration::from_millis(10));
            if writer.write_all(&frame).is_err() {
                return;
            }
        }
    });
    let deadline = std::time::Duration::from_millis(80);
    let camera = RawRgbSource::new(reader, "pipe", 32, 24, deadline).unwrap();
    let mut agent = agent(0);
    let base = SlowBase {
        during_move: tx,
        moves: 0,
    };
    let mut control = ControlLoop::new(camera, base, &agent, (32, 24), 1.0);
    let e = control
        .run_episode(&mut agent, 5, &mut RunLog::new(std::io::sink()))
        .unwrap_err();
    assert!(
        matches!(&e, LoopError::Camera(CameraError::Stale { .. })),
        "the second tick must refuse the frame sent during the first move: {e}"
    );
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert_eq!(control.base().moves, 1, "no decision after the first move");
    drop(control);
    producer.join().unwrap();
}

#[test]
fn a_collision_straight_after_a_collision_is_counted_as_a_repeat() {
    use vmsr_runtime::control::EpisodeReport;
    let mut report = EpisodeReport::starting_at(None, 8);
    let steps = [
        (Action::Forward, Outcome::Collided), // first
        (Action::Forward, Outcome::Collided), // repeat
        (Action::Forward, Outcome::Collided), // repeat
        (Action::Left, Outcome::Turned),
        (Action::Forward, Outcome::Collided), // first again: it turned in between
        (Action::Forward, Outcome::Moved),
        (Action::Forward, Outcome::Collided), // first
    ];
    for (action, outcome) in steps {
        report.record(action, outcome, None);
    }
    assert_eq!(report.forward_collisions, 5);
    assert_eq!(report.repeat_forward_collisions, 2);
}

#[test]
fn a_blocked_forward_reads_stay_only_when_the_move_that_happened_is_shown() {
    use vmsr_runtime::config::PrevAction;
    for rule in [PrevAction::Chosen, PrevAction::Happened] {
        let mut agent = agent(4);
        agent.executor_mut().set_prev_action(rule);
        let base = MockBase::responding(|action, _| {
            Ok(if action == Action::Forward {
                Outcome::Collided
            } else {
                obedient_outcome(action)
            })
        });
        let mut control = ControlLoop::new(MockCamera::changing(), base, &agent, (64, 48), 1.0);
        let mut blocked = 0;
        for _ in 0..40 {
            let tick = control.tick(&mut agent).unwrap();
            let shown = agent.episode().prev_action();
            match (tick.decision.action, rule) {
                (Action::Forward, PrevAction::Happened) => {
                    blocked += 1;
                    assert_eq!(shown, Action::Stay, "nothing moved");
                }
                (a, _) => assert_eq!(shown, a, "{rule:?}: the chosen action"),
            }
        }
        if rule == PrevAction::Happened {
            assert!(blocked > 0, "some forward was tried");
        }
    }
}
