//! Hardware in the loop: the real Create 2 driver over the emulator's pseudo-terminal, and
//! every failure case of docs/create2.md's last section against the emulator's fault switches.
//! Emulated time runs faster than real time; checks on timing are loose (shared machine).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use vmsr_runtime::create2::{Create2, DriverSettings, OiMode, SerialConnector};
use vmsr_runtime::hal::{Base, Error as _, ErrorKind, Outcome};
use vmsr_runtime::pose::Pose;
use vmsr_runtime::Action;
use vmsr_sim::emulator::{EmulatorHandle, EmulatorOptions};
use vmsr_sim::robot::read_pose;
use vmsr_sim::Building;

#[path = "support/hil.rs"]
mod hil;

const SCALE: f64 = 4.0;

/// A 4 m x 3 m room: free for x in 0.1..4.1, y in 0.1..3.1.
fn room() -> Arc<Building> {
    Arc::new(Building::walled_room("room", 4.0, 3.0))
}

struct Rig {
    emulator: EmulatorHandle,
    link: PathBuf,
    start: Pose,
}

fn rig(name: &str, start: Pose) -> Rig {
    rig_with(name, start, (0, 0))
}

fn rig_with(name: &str, start: Pose, encoders: (i16, i16)) -> Rig {
    let dir = std::env::temp_dir().join(format!("vmsr-hil-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("create2");
    let mut o = EmulatorOptions::new(start);
    o.time_scale = SCALE;
    o.seed = 3;
    o.link = Some(link.clone());
    o.encoders = encoders;
    let emulator = EmulatorHandle::spawn(room(), o).expect("the emulator starts");
    Rig {
        emulator,
        link,
        start,
    }
}

fn settings() -> DriverSettings {
    DriverSettings {
        // Real-time limits, met easily at 4x emulated time.
        reconnect_backoff: Duration::from_millis(50),
        ..DriverSettings::default()
    }
}

fn connect(r: &Rig) -> Create2<SerialConnector> {
    let port = SerialConnector::new(r.link.to_string_lossy(), 115_200);
    Create2::connect(port, settings(), r.start).expect("the driver connects")
}

fn true_pose(r: &Rig) -> Pose {
    read_pose(&r.emulator.pose_handle())
}

/// The emulator reads the driver's last Drive Direct a moment after it is written.
fn assert_stopped(r: &Rig) {
    wait_until("the wheels to stop", Duration::from_millis(500), || {
        r.emulator.stats().wheel_speeds_mm_s == (0.0, 0.0)
    });
}

fn near(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

fn wait_until(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        if ok() {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("timed out waiting for {what}");
}

#[test]
fn connect_enters_safe_and_a_step_moves_forty_centimetres() {
    let r = rig("step", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    assert_eq!(robot.mode(), Some(OiMode::Safe));
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    let p = true_pose(&r);
    assert!(near(p.x, 1.4, 0.02) && near(p.y, 1.5, 0.01), "true {p:?}");
    let o = robot.pose().unwrap();
    assert!(
        near(o.x, p.x, 0.01) && near(o.y, p.y, 0.01),
        "odometry {o:?} vs {p:?}"
    );
    assert_eq!(robot.execute(Action::Left).unwrap(), Outcome::Turned);
    assert!(near(
        true_pose(&r).heading,
        30f32.to_radians(),
        2f32.to_radians()
    ));
    assert_eq!(robot.execute(Action::Right).unwrap(), Outcome::Turned);
    assert_eq!(robot.execute(Action::Right).unwrap(), Outcome::Turned);
    let h = true_pose(&r).heading;
    assert!(near(h, -30f32.to_radians(), 2f32.to_radians()), "{h}");
    assert!(near(robot.pose().unwrap().heading, h, 1f32.to_radians()));
    assert_eq!(robot.execute(Action::Stay).unwrap(), Outcome::Stayed);
    assert_stopped(&r);
}

#[test]
fn a_wall_is_a_bump_the_robot_backs_off_from() {
    // 0.5 m from the east wall (x = 4.1), facing it: the second step hits it.
    let r = rig("bump", Pose::new(3.4, 1.5, 0.0));
    let mut robot = connect(&r);
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    let out = robot.execute(Action::Forward).unwrap();
    assert_eq!(out, Outcome::Bumper);
    assert!(out.is_collision());
    let p = true_pose(&r);
    assert!(p.x < 4.1 - 0.17 - 0.03, "backed off: {p:?}");
    assert!(robot.stats().bumps >= 1);
    assert_stopped(&r);
    // Turning away works again.
    assert_eq!(robot.execute(Action::Left).unwrap(), Outcome::Turned);
}

#[test]
fn corrupt_duplicated_dropped_bytes_and_text_never_fake_values() {
    let r = rig("noise", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    let f = r.emulator.faults();
    f.set_corrupt_probability(0.003);
    f.set_duplicate_probability(0.002);
    f.set_drop_probability(0.002);
    f.set_text_between_frames(Some("bl-start\r\n"));
    for a in [
        Action::Forward,
        Action::Left,
        Action::Forward,
        Action::Right,
    ] {
        assert!(!robot.execute(a).unwrap().is_collision(), "{a:?}");
    }
    let p = true_pose(&r);
    let o = robot.pose().unwrap();
    assert!(
        near(o.x, p.x, 0.02) && near(o.y, p.y, 0.02) && near(o.heading, p.heading, 0.03),
        "a corrupt frame moved the odometry: {o:?} vs true {p:?}"
    );
    let s = robot.stats().parser;
    assert!(s.bad_frames() > 0 && s.skipped_bytes > 0, "{s:?}");
    assert!(s.frames > 50);
}

#[test]
fn a_stray_19_before_every_frame_loses_no_frame() {
    // docs/create2.md: a frame that starts `19 19 N ...` was lost because the second 19 was not
    // re-tried as a header after a bad length byte.
    let r = rig("nineteen", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    r.emulator.faults().set_text_between_frames(Some("\u{13}"));
    let before = robot.stats().parser;
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    assert_eq!(robot.execute(Action::Left).unwrap(), Outcome::Turned);
    let after = robot.stats().parser;
    let frames = after.frames - before.frames;
    assert!(
        after.bad_length - before.bad_length >= frames - 2,
        "{after:?}"
    );
    assert!(
        frames > 20 && after.bad_checksum == before.bad_checksum,
        "{after:?}"
    );
    assert!(near(true_pose(&r).x, 1.4, 0.02));
}

#[test]
fn encoder_wrap_in_both_directions_is_a_small_step() {
    // docs/create2.md: encoder wrap while driving backwards computed as a huge forward jump.
    // A right turn runs the right wheel backwards across -32768 and the left one forwards
    // across +32767.
    let r = rig_with("wrap", Pose::new(2.0, 1.5, 0.0), (32_700, -32_700));
    let mut robot = connect(&r);
    assert_eq!(robot.execute(Action::Right).unwrap(), Outcome::Turned);
    let (l, rr) = r.emulator.stats().encoders;
    assert!(l < 0 && rr > 0, "both wrapped: {l} {rr}");
    let p = robot.pose().unwrap();
    assert!(
        near(p.heading, -30f32.to_radians(), 2f32.to_radians()),
        "{p:?}"
    );
    assert!(near(p.x, 2.0, 0.01) && near(p.y, 1.5, 0.01), "{p:?}");
    // And a forward step back across the wraps.
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    assert!(robot.pose().unwrap().distance(&p) > 0.38);
    assert_eq!(robot.stats().odometry_glitches, 0);
}

#[test]
fn silence_stops_the_wheels_within_the_frame_timeout_then_recovers() {
    let r = rig("silence", Pose::new(0.6, 1.5, 0.0));
    let mut robot = connect(&r);
    let faults = r.emulator.faults().clone();
    let speeds = {
        let h = &r.emulator;
        move || h.stats().wheel_speeds_mm_s
    };
    std::thread::scope(|s| {
        let mover = s.spawn(|| robot.execute(Action::Forward).map(|o| (o, robot.stats())));
        wait_until("the step to start", Duration::from_secs(2), || {
            speeds().0 > 0.0
        });
        faults.set_silence(true);
        let silenced = Instant::now();
        wait_until("the wheels to stop", Duration::from_secs(2), || {
            speeds() == (0.0, 0.0)
        });
        let stopped_after = silenced.elapsed();
        assert!(
            stopped_after < Duration::from_millis(600),
            "{stopped_after:?}"
        );
        std::thread::sleep(Duration::from_millis(150));
        faults.set_silence(false);
        let (outcome, stats) = mover
            .join()
            .unwrap()
            .expect("the step completes after recovery");
        assert_eq!(outcome, Outcome::Moved);
        assert!(
            stats.watchdog_stops >= 1 && stats.reconnects >= 1,
            "{stats:?}"
        );
    });
    let p = true_pose(&r);
    assert!(near(p.x, 1.0, 0.05), "the step still went 40 cm: {p:?}");
}

#[test]
fn endless_silence_ends_in_a_timeout_error_with_the_wheels_stopped() {
    let r = rig("mute", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    r.emulator.faults().set_silence(true);
    let e = robot.execute(Action::Forward).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.to_string().contains("no valid sensor frame"), "{e}");
    assert_stopped(&r);
}

#[test]
fn a_hang_up_reconnects_and_resends_start_safe_and_stream() {
    let r = rig("hangup", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    let before = r.emulator.stats().pty;
    r.emulator.faults().hang_up();
    wait_until("the hang-up", Duration::from_secs(2), || {
        r.emulator.stats().hang_ups == 1
    });
    assert_ne!(r.emulator.stats().pty, before);
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    assert!(robot.stats().reconnects >= 1);
    assert_eq!(robot.mode(), Some(OiMode::Safe));
    assert!(near(true_pose(&r).x, 1.4, 0.03));
}

#[test]
fn a_drop_to_passive_reenters_safe() {
    let r = rig("passive", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    r.emulator.faults().force_passive();
    wait_until("passive", Duration::from_secs(2), || {
        r.emulator.stats().mode == Some(OiMode::Passive)
    });
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    assert!(robot.stats().safe_reentries >= 1);
    assert_eq!(r.emulator.stats().mode, Some(OiMode::Safe));
}

#[test]
fn a_cliff_stops_and_reports_a_collision_and_a_wheel_drop_refuses_to_drive() {
    let r = rig("cliff", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    r.emulator.faults().set_cliffs([false, true, false, false]);
    let before = true_pose(&r);
    let out = robot.execute(Action::Forward).unwrap();
    assert_eq!(out, Outcome::Cliff);
    assert!(out.is_collision());
    assert_stopped(&r);
    // It backed off: no further forward than where it started, give or take the stop.
    assert!(true_pose(&r).x <= before.x + 0.02, "{:?}", true_pose(&r));
    // The cliff is still there: the next step is refused by the robot again.
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Cliff);
    r.emulator.faults().set_cliffs([false; 4]);
    assert_eq!(robot.execute(Action::Left).unwrap(), Outcome::Turned);
    r.emulator.faults().set_wheel_drops(true, false);
    let e = robot.execute(Action::Forward).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Safety, "{e}");
    assert_stopped(&r);
}

#[test]
fn a_cliff_that_stays_ends_the_run_after_the_limit_instead_of_backing_off_blind() {
    use vmsr_runtime::create2::{DriverError, CLIFF_LIMIT};
    let r = rig("cliff-limit", Pose::new(2.0, 1.5, 0.0));
    let mut robot = connect(&r);
    r.emulator.faults().set_cliffs([false, false, true, false]);
    // A stay moves nothing but still sees the cliff: it counts too.
    let actions = [Action::Left, Action::Stay, Action::Right, Action::Stay];
    for &action in actions.iter().cycle().take(CLIFF_LIMIT as usize - 1) {
        let want = if action == Action::Stay {
            Outcome::Stayed
        } else {
            Outcome::Cliff
        };
        assert_eq!(robot.execute(action).unwrap(), want, "{action:?}");
    }
    let e = robot.execute(Action::Forward).unwrap_err();
    assert!(
        matches!(e, DriverError::Cliff { ticks, .. } if ticks == CLIFF_LIMIT),
        "{e}"
    );
    assert_eq!(e.kind(), ErrorKind::Safety);
    assert!(e.to_string().contains("in a row"), "{e}");
    assert_stopped(&r);
}

#[test]
fn firmware_that_reports_the_mode_one_too_high_still_works() {
    let r = rig("offbyone", Pose::new(1.0, 1.5, 0.0));
    r.emulator.faults().set_mode_off_by_one(true);
    let mut robot = connect(&r);
    assert_eq!(robot.mode(), Some(OiMode::Safe));
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    assert_eq!(robot.stats().safe_reentries, 0);
}

#[test]
fn the_clean_button_cuts_a_move_short_and_refuses_every_move_after() {
    use vmsr_runtime::create2::DriverError;
    use vmsr_sim::emulator::faults::CLEAN;
    let r = rig("clean", Pose::new(1.0, 1.5, 0.0));
    let mut robot = connect(&r);
    let before = true_pose(&r);
    // Pressed a quarter of the way into a 1.6 s (emulated) step, held 0.4 s real.
    let faults = r.emulator.faults().clone();
    let press = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs_f64(0.4 / SCALE));
        faults.set_buttons(CLEAN);
        std::thread::sleep(Duration::from_millis(400));
        faults.set_buttons(0);
    });
    let started = Instant::now();
    let e = robot.execute(Action::Forward).unwrap_err();
    let took = started.elapsed();
    press.join().unwrap();
    assert!(matches!(e, DriverError::StopButton { .. }), "{e}");
    assert_eq!(e.kind(), ErrorKind::Stopped);
    assert!(e.to_string().contains("Clean button"), "{e}");
    assert!(robot.stop_pressed());
    assert_stopped(&r);
    // Cut short: well under the 40 cm step.
    let went = true_pose(&r).x - before.x;
    assert!(went < 0.3, "went {went} m");
    // It waited, in Safe mode, for the button to come up before returning.
    assert!(took >= Duration::from_millis(400), "{took:?}");
    assert_eq!(r.emulator.stats().mode, Some(OiMode::Safe));
    // Latched: nothing moves again on this driver.
    for action in [Action::Left, Action::Stay] {
        let e = robot.execute(action).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Stopped, "{action:?}: {e}");
    }
    drop(robot);
    wait_until("passive", Duration::from_secs(2), || {
        r.emulator.stats().mode == Some(OiMode::Passive)
    });
    assert_stopped(&r);
}

#[test]
fn dropping_the_driver_leaves_the_robot_stopped_and_passive() {
    let r = rig("park", Pose::new(1.0, 1.5, 0.0));
    let robot = connect(&r);
    drop(robot);
    wait_until("passive", Duration::from_secs(2), || {
        r.emulator.stats().mode == Some(OiMode::Passive)
    });
    assert_stopped(&r);
}

#[test]
fn a_dead_port_is_a_clear_error() {
    let e = Create2::connect(
        SerialConnector::new("/nonexistent/ttyUSB9", 115_200),
        settings(),
        Pose::default(),
    )
    .err()
    .expect("no such port");
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert!(e.to_string().contains("/nonexistent/ttyUSB9"), "{e}");
}

fn vmsr() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_vmsr"))
}

#[test]
fn probe_prints_mode_battery_bumpers_cliffs_and_encoders_without_moving() {
    let r = rig("probe", Pose::new(1.0, 1.5, 0.0));
    let out = vmsr()
        .args([
            "create2",
            "probe",
            "--count",
            "3",
            "--every-ms",
            "30",
            "--port",
        ])
        .arg(&r.link)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    for l in &lines {
        assert_eq!(l["mode"], "passive", "{l}");
        assert!(l["battery"]["voltage_mv"].as_u64().unwrap() > 10_000, "{l}");
        assert_eq!(l["bumps"]["left"], false);
        assert_eq!(l["cliffs"].as_array().unwrap().len(), 4);
        assert!(l["encoders"]["left"].is_i64());
        assert!(l["parser"]["frames"].as_u64().unwrap() > 0);
    }
    assert_eq!(r.emulator.stats().wheel_speeds_mm_s, (0.0, 0.0));
}

#[test]
fn probe_on_a_missing_port_fails_naming_it() {
    let out = vmsr()
        .args([
            "create2",
            "probe",
            "--count",
            "1",
            "--port",
            "/dev/nonexistent-create2",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/nonexistent-create2"), "{err}");
}

/// The whole loop as a user runs it: `vmsr run` with `port = "emulator"` starts the emulator,
/// drives it with the real driver and renders the camera from the emulated pose.
#[test]
fn vmsr_run_hardware_in_the_loop() {
    let dir = std::env::temp_dir().join(format!("vmsr-hil-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("firmware_config/hil.toml"))
        .unwrap()
        .replace("time_scale = 4.0", "time_scale = 10.0")
        .replace(
            "models = \"../models\"",
            &format!("models = {:?}", root.join("models")),
        );
    assert!(
        text.contains(&format!("{:?}", root.join("models"))),
        "{text}"
    );
    let config = dir.join("hil.toml");
    std::fs::write(&config, text).unwrap();
    let out_dir = dir.join("out");
    let out = vmsr()
        .args(["run", "--steps", "24", "--seed", "1", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("hil: 24 steps"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["steps"], 24);
    assert!(summary["forwards"].as_u64().unwrap() > 0, "{summary}");
    assert!(
        summary["odometry_drift_m"].as_f64().unwrap() < 0.05,
        "{summary}"
    );
    assert!(
        summary["metrics"]["max_geodesic_m"].as_f64().unwrap() > 0.5,
        "{summary}"
    );
    let log = std::fs::read_to_string(out_dir.join("run.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 24);
    // On the robot the log has wall-clock times: increasing, and moves take real time.
    let times: Vec<f64> = log
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["time_s"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!(times.windows(2).all(|w| w[1] >= w[0]), "{times:?}");
    assert!(times[23] > 0.5, "{times:?}");
    assert!(out_dir.join("trajectory.png").exists());
}

/// The shipped models' agent (the closed loop needs real nets).
fn agent() -> vmsr_runtime::executor::ExploreAgent {
    use vmsr_runtime::config::{ActionMode, PrevAction, ZMode};
    use vmsr_runtime::executor::{AgentSettings, ExploreAgent, MAX_HIDDEN};
    use vmsr_runtime::nets::{model_paths, Affordance, Subroutine};
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let [_, aff, sub] = model_paths(&models);
    let settings = AgentSettings {
        z: ZMode::Affordance,
        action: ActionMode::Sample,
        prev_action: PrevAction::Chosen,
        seed: 0,
    };
    ExploreAgent::new(
        Affordance::load(&aff, 1).unwrap(),
        Subroutine::load(&sub, 1, MAX_HIDDEN).unwrap(),
        settings,
    )
    .unwrap()
}

#[test]
fn a_camera_that_stops_delivering_stops_the_run_with_the_wheels_stopped() {
    use vmsr_runtime::camera::CommandSource;
    use vmsr_runtime::control::{ControlLoop, LoopError, RunLog, NOMINAL_TICK_S};
    let r = rig("camera", Pose::new(1.0, 1.5, 0.0));
    let robot = connect(&r);
    // Three 80x60 frames, then nothing.
    let camera = CommandSource::spawn(
        "sh",
        &["-c".into(), "head -c 43200 /dev/zero; sleep 30".into()],
        80,
        60,
        Duration::from_millis(150),
    )
    .unwrap();
    let mut agent = agent();
    let mut control = ControlLoop::new(camera, robot, &agent, (80, 60), NOMINAL_TICK_S);
    let mut log = RunLog::new(Vec::new());
    let e = control.run_episode(&mut agent, 10, &mut log).unwrap_err();
    match &e {
        LoopError::Camera(c) => assert_eq!(c.kind(), ErrorKind::Timeout, "{e}"),
        other => panic!("expected a camera timeout, got {other}"),
    }
    assert_stopped(&r);
    let (_, robot) = control.into_parts();
    assert_eq!(robot.mode(), Some(OiMode::Safe));
}

/// As a user runs it on the robot: `vmsr create2 emulate` in one process, `vmsr run` on its
/// port with a replayed camera in another; Ctrl-C leaves the robot stopped and in Passive.
#[test]
fn ctrl_c_leaves_the_robot_stopped_and_passive() {
    use std::process::Stdio;
    let dir = std::env::temp_dir().join(format!("vmsr-hil-ctrlc-{}", std::process::id()));
    let frames = hil::frames(&dir);
    let link = dir.join("create2");
    let emulator = hil::Emulator::start(&link, &[]);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = format!(
        r#"backend = "create2"
[robot]
radius_m = 0.17
step_m = 0.40
turn_deg = 30.0
[camera]
height_m = 1.2
pitch_deg = -15.0
hfov_deg = 60.0
width = 80
height = 60
[camera.source]
kind = "folder"
path = {frames:?}
loop = true
[create2]
port = {link:?}
[agent]
models = {models:?}
z = "affordance"
action = "sample"
steps = 400
seed = 0
"#,
        models = root.join("models")
    );
    let config_path = dir.join("robot.toml");
    std::fs::write(&config_path, config).unwrap();
    let mut run = vmsr()
        .arg("run")
        .arg("--config")
        .arg(&config_path)
        .arg("--out")
        .arg(dir.join("out"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Let it drive a few steps, then press Ctrl-C.
    wait_until("the robot to drive", Duration::from_secs(20), || {
        emulator.any(|l| l.contains("mode Safe") && !l.contains("wheels 0/0"))
    });
    let killed = std::process::Command::new("kill")
        .args(["-INT", &run.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let exit = run.wait().unwrap();
    let out = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // 128 + SIGINT, as a shell reports it; a service manager tells it from a failure.
    assert_eq!(exit.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted by SIGINT"), "{stderr}");
    // The emulator's status lines after the run ended: stopped and Passive.
    let last = emulator.line_after(emulator.count(), 1);
    assert!(
        last.contains("mode Passive") && last.contains("wheels 0/0"),
        "{last}"
    );
    emulator.stop();
    assert!(!link.exists(), "the emulator removes its link on SIGTERM");
}
