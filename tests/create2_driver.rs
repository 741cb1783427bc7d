//! The Create 2 driver against the shared serial-link double: every byte it must write and
//! every frame the robot sends is written out, and the driver's timeouts, watchdog and
//! reconnect backoff run on a manual clock, so they are checked to the millisecond without
//! waiting for them.

use std::time::{Duration, Instant};
use vmsr_runtime::create2::{
    encode_frame, Command, Create2, DriverSettings, SensorValues, STREAM_IDS,
};
use vmsr_runtime::hal::{Base, Clock, Error as _, ErrorKind};
use vmsr_runtime::mock::{LinkTx, ManualClock, MockConnector};
use vmsr_runtime::{Action, Pose};

fn bytes(cmd: Command) -> Vec<u8> {
    cmd.encode().unwrap().to_vec()
}

/// One sensor frame of the driver's stream, the robot at rest in OI mode `mode`.
fn frame(mode: i32) -> Vec<u8> {
    let mut v = SensorValues::default();
    for &id in &STREAM_IDS {
        v.set(id, 0);
    }
    v.set(35, mode);
    v.set(25, 2000);
    v.set(26, 2696);
    v.set(22, 15_000);
    encode_frame(&STREAM_IDS, &v).unwrap().to_vec()
}

/// Open, Start, stream, first frame (Passive), Safe, a frame in Safe: what a connect is.
fn handshake() -> Vec<LinkTx> {
    vec![
        LinkTx::Open,
        LinkTx::Write(bytes(Command::Start)),
        LinkTx::Write(bytes(Command::stream(&STREAM_IDS).unwrap())),
        LinkTx::Read(frame(1)),
        LinkTx::Write(bytes(Command::Safe)),
        LinkTx::Read(frame(2)),
    ]
}

fn settings() -> DriverSettings {
    DriverSettings {
        frame_timeout: Duration::from_millis(100),
        connect_timeout: Duration::from_secs(1),
        reconnect_attempts: 3,
        reconnect_backoff: Duration::from_millis(100),
        ..DriverSettings::default()
    }
}

#[test]
fn a_silent_robot_trips_the_watchdog_and_a_failed_reconnect_ends_the_move() {
    let clock = ManualClock::default();
    let mut script = handshake();
    // The robot goes quiet: the watchdog stops the wheels, waits one more timeout, and the
    // port is gone on every reconnect.
    script.push(LinkTx::Write(bytes(Command::drive_direct(0, 0).unwrap())));
    script.extend([LinkTx::Refuse, LinkTx::Refuse, LinkTx::Refuse]);
    let link = MockConnector::new(script, clock.clone());
    let wall = Instant::now();
    let mut robot =
        Create2::connect_with_clock(link.clone(), settings(), Pose::default(), clock.clone())
            .unwrap();
    // 30 ms settle after requesting the stream.
    assert_eq!(clock.now(), Duration::from_millis(30));
    let connected = clock.now();
    let e = robot.execute(Action::Forward).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    assert!(e.to_string().contains("3"), "names the attempts: {e}");
    let stats = robot.stats();
    assert_eq!(stats.watchdog_stops, 1);
    assert_eq!(stats.reconnects, 0);
    // On the clock: the watchdog's 100 ms since the last frame (the drain's read among them),
    // one more 100 ms on the same link, then backoffs of 100, 200 and 400 ms before the three
    // refused opens.
    let spent = clock.now() - connected;
    assert_eq!(spent, Duration::from_millis(100 + 100 + 700), "{spent:?}");
    drop(robot);
    link.done();
    assert!(
        wall.elapsed() < Duration::from_secs(5),
        "a manual clock never waits: {:?}",
        wall.elapsed()
    );
}

#[test]
fn a_robot_that_never_enters_safe_is_refused_after_the_connect_timeout() {
    let clock = ManualClock::default();
    let mut script = handshake();
    // Every frame after Safe still says Passive.
    script.pop();
    script.push(LinkTx::Read([frame(1), frame(1)].concat()));
    // Refused, the driver is dropped: it stops the wheels, pauses the stream and leaves the
    // robot in Passive.
    script.extend([
        LinkTx::Write(bytes(Command::drive_direct(0, 0).unwrap())),
        LinkTx::Write(bytes(Command::PauseStream(false))),
        LinkTx::Write(bytes(Command::Start)),
    ]);
    let link = MockConnector::new(script, clock.clone());
    let e = Create2::connect_with_clock(link.clone(), settings(), Pose::default(), clock.clone())
        .err()
        .expect("never Safe");
    assert_eq!(e.kind(), ErrorKind::Safety, "{e}");
    assert!(e.to_string().contains("Passive"), "names the mode: {e}");
    // The Safe wait gave up at the connect timeout, in 15 ms reads.
    let safe_wait = clock.now() - Duration::from_millis(30);
    assert!(
        safe_wait >= Duration::from_secs(1) && safe_wait < Duration::from_millis(1015),
        "{safe_wait:?}"
    );
    link.done();
}

#[test]
fn an_unexpected_write_fails_loudly() {
    let clock = ManualClock::default();
    // A script that expects Safe where the driver sends Start.
    let script = vec![LinkTx::Open, LinkTx::Write(bytes(Command::Safe))];
    let link = MockConnector::new(script, clock.clone());
    let r = std::panic::catch_unwind(move || {
        let _ = Create2::connect_with_clock(link, settings(), Pose::default(), clock);
    });
    assert!(
        r.is_err(),
        "the double must refuse a write it was not told to expect"
    );
}
