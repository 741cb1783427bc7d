//! The control loop with a base that reports telemetry (`Base::telemetry`), as the Create 2
//! driver does: each step's log line has the events of that step and the battery after it, a
//! battery below the minimum ends the run before the next step with the wheels stopped, the
//! progress callback sees every logged line, and a base that reports nothing (the simulator)
//! logs what it always logged.

#[path = "support/tiny.rs"]
mod tiny;

use std::cell::RefCell;
use std::rc::Rc;
use vmsr_runtime::control::{run_log, ControlLoop, LoopError, RunLog};
use vmsr_runtime::executor::ExploreAgent;
use vmsr_runtime::hal::Base;
use vmsr_runtime::mock::{MockBase, MockCamera};
use vmsr_runtime::telemetry::{BaseEvent, Battery, EventCounts, Telemetry};
use vmsr_runtime::Action;

fn agent() -> ExploreAgent {
    tiny::agent(3)
}

/// A robot's telemetry: the battery starts at 20 % and loses 1 % an action, and the base
/// stalls once, on its third action (the counts are since it connected, as the driver's).
fn draining(actions: u32) -> Telemetry {
    let actions = actions as u16;
    let mut events = EventCounts::default();
    events.set(BaseEvent::Stall, u64::from(actions >= 3));
    Telemetry {
        events,
        battery: Some(Battery::new(200 - 10 * actions, 1000, Some(15_000))),
    }
}

/// A base that reports [`draining`] telemetry, as the Create 2 driver does.
fn draining_base() -> MockBase {
    MockBase::obedient().with_telemetry(draining)
}

#[test]
fn each_step_logs_its_events_and_battery_and_a_low_battery_stops_the_wheels() {
    let mut agent = agent();
    let base = draining_base();
    let seen = Rc::new(RefCell::new(Vec::new()));
    let shown = Rc::clone(&seen);
    let mut control = ControlLoop::new(MockCamera::changing(), base, &agent, (32, 24), 1.0)
        .with_low_battery_stop(15.0)
        .with_progress(Box::new(move |record, planned| {
            shown.borrow_mut().push((record.step, planned));
        }));
    let mut log = RunLog::new(Vec::new());
    let e = control.run_episode(&mut agent, 20, &mut log).unwrap_err();
    // 20 % before the first step, 1 % less after each: 14 % before the seventh.
    match &e {
        LoopError::LowBattery {
            percent,
            min_percent,
            battery,
        } => {
            assert_eq!((*percent, *min_percent), (14.0, 15.0));
            assert_eq!(battery.charge_mah, 140);
        }
        other => panic!("expected a low battery, got {other}"),
    }
    assert!(e.to_string().contains("below the 15 % minimum"), "{e}");
    let (_, base) = control.into_parts();
    assert_eq!(base.executed().len(), 6);
    assert_eq!(base.stops(), 1, "the wheels stopped at the low battery");

    let text = String::from_utf8(log.into_inner()).unwrap();
    let entries = run_log::parse(&text).unwrap();
    assert_eq!(entries.len(), 6);
    for (i, entry) in entries.iter().enumerate() {
        let b = entry.battery.expect("a battery on every step");
        assert_eq!(b.percent, Some(19.0 - i as f64), "step {i}");
        assert_eq!(b.voltage_mv, Some(15_000));
        // The stall happened during the third action only.
        let expected: &[BaseEvent] = if i == 2 { &[BaseEvent::Stall] } else { &[] };
        assert_eq!(entry.events, expected, "step {i}");
    }
    assert_eq!(
        seen.borrow().as_slice(),
        &(0..6).map(|s| (s, 20)).collect::<Vec<_>>()[..],
        "every logged step shown, with the steps planned"
    );
}

#[test]
fn without_telemetry_or_a_minimum_nothing_changes() {
    let run = |base: MockBase, min: f64| {
        let mut agent = agent();
        let mut control = ControlLoop::new(MockCamera::changing(), base, &agent, (32, 24), 1.0)
            .with_low_battery_stop(min);
        let mut log = RunLog::new(Vec::new());
        control.run_episode(&mut agent, 8, &mut log).unwrap();
        assert_eq!(
            control.telemetry().is_some(),
            control.base().telemetry().is_some()
        );
        String::from_utf8(log.into_inner()).unwrap()
    };
    // A base that reports nothing: the loop cannot see a battery, so it neither logs nor
    // stops on it.
    let plain = run(MockBase::obedient(), 15.0);
    assert_eq!(run_log::parse(&plain).unwrap().len(), 8);
    assert!(!plain.contains("battery") && !plain.contains("events"));
    // Telemetry and the stop off: logged, and all 8 steps run.
    let logged = run(draining_base(), 0.0);
    assert_eq!(run_log::parse(&logged).unwrap().len(), 8);
    assert!(logged.contains("\"battery\"") && logged.contains("\"events\":[\"stall\"]"));
}

#[test]
fn a_base_borrowed_by_the_loop_still_reports_its_telemetry() {
    let mut base = draining_base();
    assert_eq!(base.telemetry(), Some(draining(0)));
    base.execute(Action::Forward).unwrap();
    let borrowed = &mut base;
    assert_eq!(Base::telemetry(&borrowed), Some(draining(1)));
    // The default: nothing known.
    assert_eq!(MockBase::obedient().telemetry(), None);
    let mut agent = agent();
    let mut control = ControlLoop::new(MockCamera::changing(), &mut base, &agent, (32, 24), 1.0)
        .with_low_battery_stop(15.0);
    let mut log = RunLog::new(Vec::new());
    // 19 % before the first step, 14 % before the sixth.
    let e = control.run_episode(&mut agent, 20, &mut log).unwrap_err();
    assert!(matches!(e, LoopError::LowBattery { .. }), "{e}");
    drop(control);
    assert_eq!(base.executed().len(), 6);
}
