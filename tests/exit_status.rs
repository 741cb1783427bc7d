//! Exit statuses as a service manager sees them: `vmsr run` and `vmsr goto` stopped by SIGINT
//! exit 130 and by SIGTERM 143, with the wheels stopped, the robot left in Passive and the run's
//! log and summary written; a safety stop (a cliff that stays, a wheel drop) exits 4. The
//! processes are run as a user runs them: the simulator, and the real driver against `vmsr
//! create2 emulate` in its own process, whose status lines show the robot's mode and wheels.

#[path = "support/hil.rs"]
mod hil;

use hil::{emulated_robot, finish, root, signal, summary, vmsr, wait_until};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-exit-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// `vmsr run` on the shipped simulator config (its `../models` read from its own folder, not
/// from this working directory), stopped by `sig` once its log has steps.
fn stop_a_simulated_run(name: &str, sig: libc::c_int) -> (ExitStatus, String, PathBuf) {
    let dir = scratch(name);
    let out = dir.join("out");
    let mut run = vmsr();
    run.args(["run", "--steps", "1000000", "--config"])
        .arg(root().join("firmware_config/sim.toml"))
        .arg("--out")
        .arg(&out);
    let (status, stderr) = stop_once_logged(spawn_in(run, &dir), &out.join("run.jsonl"), sig);
    (status, stderr, out)
}

/// `cmd` in `dir`, its standard error piped.
fn spawn_in(mut cmd: Command, dir: &Path) -> Child {
    cmd.current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Sends `sig` to `child` once `log` has steps; its status and standard error (bounded).
fn stop_once_logged(child: Child, log: &Path, sig: libc::c_int) -> (ExitStatus, String) {
    wait_until("steps in the log", Duration::from_secs(60), || {
        lines(log) >= 5
    });
    signal(&child, sig);
    finish(child, Duration::from_secs(20))
}

#[test]
fn sigint_stops_a_simulated_run_with_130_and_a_summary_that_says_so() {
    let (status, stderr, out) = stop_a_simulated_run("sim-int", libc::SIGINT);
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted by SIGINT"), "{stderr}");
    assert!(
        !stderr.contains("error:"),
        "a requested stop is no error: {stderr}"
    );
    let s = summary(&out);
    assert_eq!(s["ended"], "signal", "{s}");
    assert_eq!(s["signal"], "SIGINT", "{s}");
    assert_eq!(s["exit_status"], 130, "{s}");
    let steps = s["steps"].as_u64().unwrap();
    assert!((5..1_000_000).contains(&steps), "{s}");
    assert_eq!(steps as usize, lines(&out.join("run.jsonl")), "{s}");
    assert_eq!(s["metrics"]["steps"], steps, "{s}");
    assert!(out.join("trajectory.png").is_file());
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
}

#[test]
fn sigterm_stops_a_simulated_run_with_143() {
    let (status, stderr, out) = stop_a_simulated_run("sim-term", libc::SIGTERM);
    assert_eq!(status.code(), Some(143), "{stderr}");
    assert!(stderr.contains("interrupted by SIGTERM"), "{stderr}");
    let s = summary(&out);
    assert_eq!(
        (&s["ended"], &s["signal"]),
        (&"signal".into(), &"SIGTERM".into())
    );
    assert_eq!(s["exit_status"], 143, "{s}");
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
}

#[test]
fn sigterm_stops_a_simulated_goto_with_143() {
    let dir = scratch("goto-term");
    let log = dir.join("goto.jsonl");
    let mut goto = vmsr();
    goto.args(["goto", "--x", "5000", "--budget", "1000000", "--config"])
        .arg(root().join("firmware_config/sim.toml"))
        .arg("--models")
        .arg(root().join("models/pointgoal"))
        .arg("--log")
        .arg(&log);
    let (status, stderr) = stop_once_logged(spawn_in(goto, &dir), &log, libc::SIGTERM);
    assert_eq!(status.code(), Some(143), "{stderr}");
    assert!(stderr.contains("interrupted by SIGTERM"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vmsr run` on `config` into `out`, in `dir`, its standard error piped.
fn spawn_run(dir: &Path, config: &Path, out: &Path) -> Child {
    let mut run = vmsr();
    run.args(["run", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out);
    spawn_in(run, dir)
}

#[test]
fn sigterm_over_hil_leaves_the_robot_stopped_and_passive_and_exits_143() {
    let dir = scratch("hil-term");
    let (emulator, config) = emulated_robot(&dir, &[], 400, "");
    let out = dir.join("out");
    let run = spawn_run(&dir, &config, &out);
    wait_until("the robot to drive", Duration::from_secs(30), || {
        emulator.any(|l| l.contains("mode Safe") && !l.contains("wheels 0/0"))
    });
    signal(&run, libc::SIGTERM);
    let (status, stderr) = finish(run, Duration::from_secs(20));
    assert_eq!(status.code(), Some(143), "{stderr}");
    assert!(
        stderr.contains("interrupted by SIGTERM") && stderr.contains("Passive"),
        "{stderr}"
    );
    let s = summary(&out);
    assert_eq!(s["backend"], "create2", "{s}");
    assert_eq!(
        (&s["ended"], &s["signal"]),
        (&"signal".into(), &"SIGTERM".into())
    );
    assert_eq!(
        s["steps"].as_u64().unwrap() as usize,
        lines(&out.join("run.jsonl"))
    );
    // What the robot saw after the exit: wheels stopped, Passive.
    emulator.assert_stopped_and_passive();
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cliff_that_stays_is_a_safety_stop_with_status_4_and_a_summary() {
    let dir = scratch("hil-cliff");
    let (emulator, config) = emulated_robot(&dir, &["--cliff-at", "0"], 400, "");
    let out = dir.join("out");
    let run = spawn_run(&dir, &config, &out);
    let (status, stderr) = finish(run, Duration::from_secs(60));
    assert_eq!(status.code(), Some(4), "{stderr}");
    assert!(
        stderr.contains("error: safety stop") && stderr.contains("cliff"),
        "{stderr}"
    );
    let s = summary(&out);
    assert_eq!(s["ended"], "safety stop", "{s}");
    assert_eq!(s["exit_status"], 4, "{s}");
    assert!(s["error"].as_str().unwrap().contains("in a row"), "{s}");
    let last = emulator.line_after(emulator.count(), 2);
    assert!(last.contains("wheels 0/0"), "{last}");
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_wheel_drop_ends_goto_with_status_4() {
    let dir = scratch("hil-drop");
    let (emulator, config) = emulated_robot(&dir, &["--wheel-drop-at", "0"], 400, "");
    let mut goto = vmsr();
    goto.args(["goto", "--x", "2", "--budget", "20", "--config"])
        .arg(&config)
        .arg("--models")
        .arg(root().join("models/pointgoal"));
    let (status, stderr) = finish(spawn_in(goto, &dir), Duration::from_secs(60));
    assert_eq!(status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("error: safety stop"), "{stderr}");
    let last = emulator.line_after(emulator.count(), 2);
    assert!(last.contains("wheels 0/0"), "{last}");
    emulator.stop();
    let _ = std::fs::remove_dir_all(&dir);
}
