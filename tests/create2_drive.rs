//! `vmsr create2 drive` and `vmsr create2 calibrate` over hardware in the loop: the real
//! driver in `vmsr` against `vmsr create2 emulate --link` in its own process, the keys and the
//! measurement piped on standard input, as a script would give them. The emulator's status
//! lines say what the robot did (its mode, wheels and pose).

#[path = "support/hil.rs"]
mod hil;

use hil::{signal, vmsr, wait_bounded, wait_until, Emulator};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus, Stdio};
use std::time::Duration;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-drive-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Waits (bounded) for a child; its status, standard output and standard error.
fn finish(mut child: Child, limit: Duration) -> (ExitStatus, String, String) {
    let mut out = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = out.read_to_string(&mut text);
        text
    });
    let mut err = child.stderr.take().unwrap();
    let err_reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = err.read_to_string(&mut text);
        text
    });
    let status = wait_bounded(&mut child, limit, "vmsr");
    (status, reader.join().unwrap(), err_reader.join().unwrap())
}

/// The emulator's pose in a status line: `pose (X, Y, H°)`.
fn emulated_pose(line: &str) -> (f64, f64, f64) {
    let inner = line
        .split("pose (")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .unwrap_or_else(|| panic!("no pose in {line}"));
    let v: Vec<f64> = inner
        .split(',')
        .map(|s| s.trim().trim_end_matches('°').parse().unwrap())
        .collect();
    (v[0], v[1], v[2])
}

/// The odometry pose `x=.. m y=.. m heading=.. deg` of the last line of `out` that has one.
fn printed_pose(out: &str) -> (f64, f64, f64) {
    let line = out
        .lines()
        .rfind(|l| l.contains("pose x="))
        .unwrap_or_else(|| panic!("no pose printed: {out}"));
    let field = |name: &str| -> f64 {
        line.split(name)
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .unwrap()
            .parse()
            .unwrap()
    };
    (field("x="), field("y="), field("heading="))
}

/// A config for a Create 2 on `port`, with a comment and a trailing comment to keep.
fn robot_config(dir: &Path, port: &Path) -> PathBuf {
    let text = format!(
        "# the robot on the test bench\r\n\
         backend = \"create2\"\n\
         [robot]\nradius_m = 0.17\nstep_m = 0.40   # one forward step\nturn_deg = 30.0\n\
         [camera]\nheight_m = 1.2\npitch_deg = -15.0\nhfov_deg = 60.0\nwidth = 80\nheight = 60\n\
         [create2]\nport = {port:?}\n",
    );
    let path = dir.join("robot.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `vmsr ARGS` with `input` on standard input (closed after it).
fn run_with_input(args: &[&str], config: &Path, input: &str) -> (ExitStatus, String, String) {
    let mut child = vmsr()
        .args(args)
        .arg("--config")
        .arg(config)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(input.as_bytes()).unwrap();
    drop(stdin);
    finish(child, Duration::from_secs(60))
}

fn assert_parked(emulator: &Emulator) {
    let last = emulator.line_after(emulator.count(), 2);
    assert!(
        last.contains("mode Passive") && last.contains("wheels 0/0"),
        "{last}"
    );
}

#[test]
fn scripted_keys_drive_the_robot_and_quit_leaves_it_stopped_and_passive() {
    let dir = scratch("keys");
    let emulator = Emulator::start(&dir.join("create2"), &[]);
    let config = robot_config(&dir, &emulator.link);
    let before = emulated_pose(&emulator.now());
    // Forward, left, right, quit; the keys after `q` are never acted on.
    let (status, out, err) = run_with_input(&["create2", "drive"], &config, "w\na\nd\nq\nwwww\n");
    assert_eq!(status.code(), Some(0), "{out}\n{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].starts_with("ready  mode Safe"), "{out}");
    assert!(lines[1].starts_with("forward: moved"), "{out}");
    assert!(lines[2].starts_with("left: turned"), "{out}");
    assert!(lines[3].starts_with("right: turned"), "{out}");
    assert!(lines[4].starts_with("quit: wheels stopped"), "{out}");
    assert_eq!(lines.len(), 5, "{out}");
    for line in &lines[..4] {
        for what in ["bumps", "cliffs", "wheel drops", "battery", "pose x="] {
            assert!(line.contains(what), "{line}");
        }
    }
    let (x, y, heading) = printed_pose(&out);
    assert!((x - 0.4).abs() < 0.03 && y.abs() < 0.03, "{out}");
    assert!(heading.abs() < 5.0, "{out}");
    assert_parked(&emulator);
    let after = emulated_pose(&emulator.now());
    let moved = (after.0 - before.0).hypot(after.1 - before.1);
    assert!((moved - 0.4).abs() < 0.05, "{before:?} -> {after:?}");
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_end_of_input_alone_ends_cleanly() {
    let dir = scratch("eof");
    let emulator = Emulator::start(&dir.join("create2"), &[]);
    let config = robot_config(&dir, &emulator.link);
    let (status, out, err) = run_with_input(&["create2", "drive"], &config, "");
    assert_eq!(status.code(), Some(0), "{out}\n{err}");
    assert!(
        out.contains("end of input: wheels stopped, the robot left in Passive"),
        "{out}"
    );
    assert_parked(&emulator);
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cliff_that_stays_makes_forward_keys_a_safety_stop_with_status_4() {
    let dir = scratch("cliff");
    let emulator = Emulator::start(&dir.join("create2"), &["--cliff-at", "0"]);
    let config = robot_config(&dir, &emulator.link);
    let (status, out, err) = run_with_input(&["create2", "drive"], &config, "wwwwq");
    assert_eq!(status.code(), Some(4), "{out}\n{err}");
    assert!(
        err.contains("error: safety stop") && err.contains("cliff") && err.contains("Passive"),
        "{err}"
    );
    assert!(out.contains("forward: cliff"), "{out}");
    assert_parked(&emulator);
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_while_waiting_for_a_key_parks_the_robot_and_exits_143() {
    let dir = scratch("term");
    let emulator = Emulator::start(&dir.join("create2"), &[]);
    let config = robot_config(&dir, &emulator.link);
    let mut child = vmsr()
        .args(["create2", "drive", "--config"])
        .arg(&config)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdin = child.stdin.take().unwrap();
    wait_until("Safe mode", Duration::from_secs(20), || {
        emulator.now().contains("mode Safe")
    });
    signal(&child, libc::SIGTERM);
    let (status, _, err) = finish(child, Duration::from_secs(20));
    drop(stdin);
    assert_eq!(status.code(), Some(143), "{err}");
    assert!(err.contains("interrupted by SIGTERM"), "{err}");
    assert_parked(&emulator);
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

/// What `calibrate` says odometry measured (`odometry measured X UNIT`).
fn odometry_measured(out: &str) -> f64 {
    let rest = out
        .split("odometry measured ")
        .nth(1)
        .unwrap_or_else(|| panic!("no odometry line: {out}"));
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

/// The value `calibrate` printed after `says` (`... = X (was ...`, `would be X (was ...`).
fn value_after(out: &str, says: &str) -> f64 {
    let rest = out
        .split(says)
        .nth(1)
        .unwrap_or_else(|| panic!("no `{says}`: {out}"));
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn calibrate_step_writes_the_distance_scale_and_nothing_else() {
    let dir = scratch("cal-step");
    let emulator = Emulator::start(&dir.join("create2"), &[]);
    let config = robot_config(&dir, &emulator.link);
    let before = std::fs::read_to_string(&config).unwrap();
    let (status, out, err) = run_with_input(
        &[
            "create2",
            "calibrate",
            "--measure",
            "step",
            "--count",
            "1",
            "--dry-run",
        ],
        &config,
        "0.38\n",
    );
    assert_eq!(status.code(), Some(0), "{out}\n{err}");
    // The emulated robot goes what its encoders say: about the 0.40 m step.
    let odometry = odometry_measured(&out);
    assert!((odometry - 0.40).abs() < 0.01, "{out}");
    let would = value_after(&out, "would be ");
    assert!((would - 0.38 / odometry).abs() < 2e-4, "{out}");
    assert_eq!(std::fs::read_to_string(&config).unwrap(), before);
    // 2 steps; the tape says 0.84 m: the wheels go 0.84 / odometry's metres a metre.
    let (status, out, err) = run_with_input(
        &["create2", "calibrate", "--measure", "step", "--count", "2"],
        &config,
        "0.84\n",
    );
    assert_eq!(status.code(), Some(0), "{out}\n{err}");
    let odometry = odometry_measured(&out);
    let scale = value_after(&out, "[create2] distance_scale = ");
    assert!((scale - 0.84 / odometry).abs() < 2e-4, "{out}");
    assert!(out.contains("(was 1)"), "{out}");
    // Added to [create2], the last table; every byte before it kept, comments included.
    let after = std::fs::read_to_string(&config).unwrap();
    assert_eq!(after, format!("{before}distance_scale = {scale}\n"));
    // The next connect uses it: a step is now 0.40 m by the corrected odometry, which the
    // emulated robot (true to its encoders) covers in fewer real metres.
    let (status, out, err) = run_with_input(
        &["create2", "calibrate", "--measure", "step", "--count", "1"],
        &config,
        "0.40\n",
    );
    assert_eq!(status.code(), Some(0), "{out}\n{err}");
    assert!((odometry_measured(&out) - 0.40).abs() < 0.01, "{out}");
    let again = value_after(&out, "[create2] distance_scale = ");
    assert!(
        (again - scale * 0.40 / odometry_measured(&out)).abs() < 2e-4,
        "{out}"
    );
    assert_parked(&emulator);
    // No temporary left beside it.
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(names.is_empty(), "{names:?}");
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn calibrate_turn_writes_the_turn_scale_and_refuses_wild_measurements() {
    let dir = scratch("cal-turn");
    let emulator = Emulator::start(&dir.join("create2"), &[]);
    let config = robot_config(&dir, &emulator.link);
    let before = std::fs::read_to_string(&config).unwrap();
    for (bad, says) in [
        ("nan\n", "positive number"),
        ("0\n", "positive number"),
        ("-90\n", "positive number"),
        ("1000\n", "factor"),
        ("ninety\n", "not a number"),
        ("", "no measurement"),
    ] {
        let (status, out, err) = run_with_input(
            &["create2", "calibrate", "--measure", "turn", "--count", "3"],
            &config,
            bad,
        );
        assert_eq!(status.code(), Some(1), "{bad:?}: {out}\n{err}");
        assert!(
            err.contains(says) && err.contains("unchanged"),
            "{bad:?}: {err}"
        );
        assert_eq!(std::fs::read_to_string(&config).unwrap(), before, "{bad:?}");
    }
    // 3 turns of 30 degrees; the operator saw 99 degrees.
    let (status, out, err) = run_with_input(
        &["create2", "calibrate", "--measure", "turn", "--count", "3"],
        &config,
        "99\n",
    );
    assert_eq!(status.code(), Some(0), "{out}\n{err}");
    // Each turn ends within a frame's wheel travel (well under a degree) of 30.
    let odometry = odometry_measured(&out);
    assert!((89.0..=91.0).contains(&odometry), "{out}");
    let scale = value_after(&out, "[create2] turn_scale = ");
    assert!((scale - 99.0 / odometry).abs() < 2e-4, "{out}");
    let after = std::fs::read_to_string(&config).unwrap();
    assert_eq!(after, format!("{before}turn_scale = {scale}\n"));
    assert_parked(&emulator);
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}
