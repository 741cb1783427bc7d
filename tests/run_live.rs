//! A live view of a run, as a user sees it: `vmsr run` and `vmsr goto` print a progress line
//! per step on standard error (none with `--quiet`); on a Create 2 (the real driver against
//! `vmsr create2 emulate` in its own process) each log line has the battery, the summary the
//! driver's event totals, and a battery below `[create2] min_battery_percent` stops the run
//! with status 5 (`vmsr goto` too), the wheels stopped and the robot in Passive, its message
//! printed as a requested stop's, not as an error; `vmsr report` re-draws a run
//! folder's picture, from the complete lines of a log cut short too, and refuses a folder
//! that is not a run's by name.

#[path = "support/hil.rs"]
mod hil;

use hil::{bounded, emulated_robot, robot_config, root, summary, vmsr};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::Duration;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-live-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn log_lines(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("run.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A simulated `vmsr run` of `steps` steps into `out`, with `extra` arguments.
fn sim_run(dir: &Path, out: &Path, steps: u32, extra: &[&str]) -> Output {
    vmsr()
        .args(["run", "--steps", &steps.to_string(), "--config"])
        .arg(root().join("firmware_config/sim.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn a_simulated_run_shows_each_step_and_report_redraws_its_picture_byte_for_byte() {
    let dir = scratch("sim");
    let out = dir.join("run");
    let o = sim_run(&dir, &out, 12, &[]);
    let stderr = text(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // Not a terminal: one plain line per step, no carriage returns.
    let steps: Vec<&str> = stderr.lines().filter(|l| l.starts_with("step ")).collect();
    assert_eq!(steps.len(), 12, "{stderr}");
    assert!(!stderr.contains('\r'), "{stderr:?}");
    assert!(steps[0].starts_with("step  1/12  z "), "{}", steps[0]);
    assert!(steps[11].starts_with("step 12/12  z "), "{}", steps[11]);
    for line in &steps {
        assert!(
            line.contains(" pose ") && line.ends_with("battery -"),
            "the simulator knows no battery: {line}"
        );
    }
    // The simulator's log has no key for what it does not know.
    let log = std::fs::read_to_string(out.join("run.jsonl")).unwrap();
    for key in ["events", "battery"] {
        assert!(!log.contains(key), "{key} in a simulated log");
    }
    let s = summary(&out);
    assert!(
        s.get("events").is_none() && s.get("battery").is_none(),
        "{s}"
    );
    assert!(s["start"]["x"].is_number(), "{s}");

    let picture = std::fs::read(out.join("report.png")).expect("vmsr run draws report.png");
    let png = image::load_from_memory(&picture).unwrap();
    assert!(png.width() >= 900 && png.height() >= 600);
    let again = dir.join("again.png");
    let o = vmsr()
        .arg("report")
        .arg(&out)
        .arg("--out")
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("12 steps"), "{}", text(&o.stdout));
    assert_eq!(std::fs::read(&again).unwrap(), picture, "the same picture");
    // By default into the folder, replacing the run's own.
    std::fs::remove_file(out.join("report.png")).unwrap();
    let o = vmsr().arg("report").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(std::fs::read(out.join("report.png")).unwrap(), picture);

    // Same seed, same log bytes; --quiet prints no step.
    let quiet = dir.join("quiet");
    let o = sim_run(&dir, &quiet, 12, &["--quiet"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!text(&o.stderr).contains("step "), "{}", text(&o.stderr));
    assert_eq!(
        std::fs::read(quiet.join("run.jsonl")).unwrap(),
        log.as_bytes()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn report_draws_a_log_cut_mid_line_from_its_complete_lines_and_says_so() {
    let dir = scratch("cut");
    let out = dir.join("run");
    let o = sim_run(&dir, &out, 10, &["--quiet"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // A run killed while writing its eighth line, before it wrote a summary.
    let log = std::fs::read_to_string(out.join("run.jsonl")).unwrap();
    let seventh = log.match_indices('\n').nth(6).unwrap().0;
    let cut = &log[..seventh + 40];
    std::fs::write(out.join("run.jsonl"), cut).unwrap();
    std::fs::remove_file(out.join("summary.json")).unwrap();
    std::fs::remove_file(out.join("report.png")).unwrap();
    let o = vmsr().arg("report").arg(&out).output().unwrap();
    let stderr = text(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning:") && stderr.contains("line 8 is cut short"),
        "{stderr}"
    );
    assert!(stderr.contains("7 complete lines"), "{stderr}");
    assert!(text(&o.stdout).contains("7 steps"), "{}", text(&o.stdout));
    image::open(out.join("report.png")).expect("a picture of the complete lines");
    // A bad line that is not the last is an error that names it.
    std::fs::write(
        out.join("run.jsonl"),
        format!("{}\n{log}", &log[..30]).as_bytes(),
    )
    .unwrap();
    let o = vmsr().arg("report").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    let stderr = text(&o.stderr);
    assert!(
        stderr.contains("run.jsonl") && stderr.contains("line 1"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn report_refuses_what_is_not_a_run_folder_by_name() {
    let dir = scratch("refuse");
    let refused = |args: &[&str], needles: &[&str]| {
        let o = vmsr()
            .arg("report")
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        let stderr = text(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.starts_with("error: "), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        for needle in needles {
            assert!(
                stderr.contains(needle),
                "{args:?}: no {needle:?} in {stderr}"
            );
        }
    };
    refused(&["missing"], &["missing", "no such run folder"]);
    std::fs::create_dir_all(dir.join("nolog")).unwrap();
    refused(&["nolog"], &["nolog", "no run.jsonl"]);
    std::fs::create_dir_all(dir.join("empty")).unwrap();
    std::fs::write(dir.join("empty/run.jsonl"), "").unwrap();
    refused(&["empty"], &["empty/run.jsonl", "no complete step"]);
    std::fs::write(dir.join("file"), "x").unwrap();
    refused(
        &["file"],
        &["file", "a regular file", "expected a run folder"],
    );
    // The output may not be one of the inputs, and nothing is written.
    std::fs::create_dir_all(dir.join("run")).unwrap();
    std::fs::write(dir.join("run/run.jsonl"), "").unwrap();
    refused(
        &["run", "--out", "run/run.jsonl"],
        &["--out", "one of the inputs"],
    );
    assert_eq!(std::fs::read(dir.join("run/run.jsonl")).unwrap(), b"");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_simulated_goto_shows_the_distance_left() {
    let dir = scratch("goto");
    let o = vmsr()
        .args(["goto", "--x", "30", "--budget", "4", "--config"])
        .arg(root().join("firmware_config/sim.toml"))
        .arg("--models")
        .arg(root().join("models/pointgoal"))
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{stderr}");
    let steps: Vec<&str> = stderr.lines().filter(|l| l.starts_with("step ")).collect();
    assert_eq!(steps.len(), 4, "{stderr}");
    assert!(steps[3].starts_with("step 4/4"), "{}", steps[3]);
    assert!(steps
        .iter()
        .all(|l| l.contains(" m  battery -") && l.contains("goal ")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `vmsr run` on `config` into `out` (bounded), returning its output.
fn robot_run(dir: &Path, config: &Path, out: &Path, limit: Duration) -> Output {
    let mut cmd = vmsr();
    cmd.args(["run", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .current_dir(dir);
    bounded(cmd, limit)
}

/// Runs `vmsr goto` to a goal 30 m ahead (the pose estimate's: never reached) on `config`
/// with the shipped PointGoal models and a budget of 400 steps, logging to `log` (bounded).
fn robot_goto(dir: &Path, config: &Path, log: &Path, limit: Duration) -> Output {
    let mut cmd = vmsr();
    cmd.args(["goto", "--x", "30", "--budget", "400", "--json", "--config"])
        .arg(config)
        .arg("--models")
        .arg(root().join("models/pointgoal"))
        .arg("--log")
        .arg(log)
        .current_dir(dir);
    bounded(cmd, limit)
}

/// A stop for a low battery: status 5, `says` and the low battery's message on standard
/// error; returns that.
fn stopped_by_low_battery(o: &Output, says: &str) -> String {
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{stderr}");
    assert!(stderr.contains(says), "{stderr}");
    assert_low_battery_message(&stderr);
    stderr
}

/// A low battery's message: a requested stop's, with no `error:` before it.
fn assert_low_battery_message(stderr: &str) {
    let line = stderr
        .lines()
        .find(|l| l.contains("low battery: "))
        .unwrap_or_else(|| panic!("no low-battery message: {stderr}"));
    assert!(
        line.starts_with("low battery: ")
            && line.contains("below [create2] min_battery_percent")
            && line.contains("charge the robot")
            && line.contains("Passive"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("error:"),
        "a low battery is a requested stop, not an error: {stderr}"
    );
}

#[test]
fn a_battery_that_runs_low_over_hil_stops_the_run_with_status_5() {
    let dir = scratch("hil-low");
    // Just above the default minimum of 15 %: the wheels' current takes it below in a few
    // emulated tens of seconds.
    let (emulator, config) = emulated_robot(&dir, &["--battery-percent", "15.05"], 400, "");
    let out = dir.join("out");
    let o = robot_run(&dir, &config, &out, Duration::from_secs(150));
    let stderr = stopped_by_low_battery(&o, "min_battery_percent = 15");
    // The progress line has the battery, on every step.
    let steps: Vec<&str> = stderr.lines().filter(|l| l.starts_with("step ")).collect();
    assert!(!steps.is_empty(), "{stderr}");
    assert!(
        steps
            .iter()
            .all(|l| l.contains("battery 15.") || l.contains("battery 14.")),
        "{stderr}"
    );

    let s = summary(&out);
    assert_eq!(s["ended"], "low battery", "{s}");
    assert_eq!(s["exit_status"], 5, "{s}");
    assert_eq!(s["backend"], "create2", "{s}");
    let lines = log_lines(&out);
    assert_eq!(s["steps"].as_u64().unwrap() as usize, lines.len(), "{s}");
    assert!((1..400).contains(&lines.len()), "{s}");
    for line in &lines {
        let b = &line["battery"];
        assert_eq!(b["capacity_mah"], 2696, "{line}");
        assert!(b["charge_mah"].as_u64().unwrap() > 0, "{line}");
        assert!(b["voltage_mv"].as_u64().unwrap() > 14_000, "{line}");
    }
    let last = lines.last().unwrap()["battery"]["percent"]
        .as_f64()
        .unwrap();
    assert!(last < 15.0, "stopped below the minimum: {last}");
    let battery = &s["battery"];
    assert!(battery["start"]["percent"].as_f64().unwrap() >= 15.0, "{s}");
    assert_eq!(battery["end"]["percent"].as_f64().unwrap(), last, "{s}");
    assert_eq!(battery["min_percent"], 15.0, "{s}");
    // The summary's totals are the log's events (none, unless the machine stalled the link).
    for event in [
        "stall",
        "stall_recovered",
        "reconnect",
        "safe_reentry",
        "odometry_glitch",
    ] {
        let logged = lines
            .iter()
            .filter_map(|l| l.get("events").and_then(|e| e.as_array()))
            .flatten()
            .filter(|e| e.as_str() == Some(event))
            .count();
        assert_eq!(s["events"][event], logged, "{event}: {s}");
    }
    assert!(out.join("report.png").is_file());
    // What the robot saw after the exit: wheels stopped, Passive.
    emulator.assert_stopped_and_passive();
    drop(emulator);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_battery_that_runs_low_over_hil_stops_goto_with_status_5() {
    let dir = scratch("hil-goto-low");
    // As the run above: just above the default minimum, the wheels take it below.
    let (emulator, config) = emulated_robot(&dir, &["--battery-percent", "15.05"], 400, "");
    let log = dir.join("goto.jsonl");
    let o = robot_goto(&dir, &config, &log, Duration::from_secs(150));
    let stderr = stopped_by_low_battery(&o, "min_battery_percent = 15");
    // No result printed: the drive did not end at the goal or the budget.
    assert!(o.stdout.is_empty(), "{}", text(&o.stdout));
    // The progress line has the battery and the distance left, on every step.
    let steps: Vec<&str> = stderr.lines().filter(|l| l.starts_with("step ")).collect();
    assert!(!steps.is_empty(), "{stderr}");
    assert!(
        steps.iter().all(
            |l| l.contains("goal ") && (l.contains("battery 15.") || l.contains("battery 14."))
        ),
        "{stderr}"
    );
    // Every step logged, each with the battery and the goal, the last below the minimum.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), steps.len(), "{stderr}");
    assert!((1..400).contains(&lines.len()), "{stderr}");
    for line in &lines {
        assert!(line["goal"].is_array(), "{line}");
        let b = &line["battery"];
        assert_eq!(b["capacity_mah"], 2696, "{line}");
        assert!(b["voltage_mv"].as_u64().unwrap() > 14_000, "{line}");
    }
    let last = lines.last().unwrap()["battery"]["percent"]
        .as_f64()
        .unwrap();
    assert!(last < 15.0, "stopped below the minimum: {last}");
    // What the robot saw after the exit: wheels stopped, Passive.
    emulator.assert_stopped_and_passive();
    drop(emulator);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn driver_events_over_hil_are_in_the_log_the_progress_line_and_the_summary() {
    let dir = scratch("hil-events");
    // In emulated seconds from the emulator's start, after the run has connected: a hang-up
    // (a reconnect), a drop to Passive (Safe re-entered), frames gone for a while (a stall).
    let faults = [
        "--hang-up-at",
        "16",
        "--force-passive-at",
        "24",
        "--silence-at",
        "32",
        "--silence-for",
        "1",
    ];
    let (emulator, config) = emulated_robot(&dir, &faults, 100, "");
    let out = dir.join("out");
    let o = robot_run(&dir, &config, &out, Duration::from_secs(150));
    let stderr = text(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let s = summary(&out);
    let lines = log_lines(&out);
    let mut logged = std::collections::BTreeMap::<String, u64>::new();
    for line in &lines {
        if let Some(events) = line.get("events") {
            let events = events.as_array().unwrap();
            assert!(!events.is_empty(), "an events list is never empty: {line}");
            for e in events {
                *logged.entry(e.as_str().unwrap().to_owned()).or_default() += 1;
            }
        }
    }
    for (event, total) in s["events"].as_object().unwrap() {
        let n = logged.get(event).copied().unwrap_or(0);
        assert_eq!(total.as_u64(), Some(n), "{event}: {s}");
    }
    for event in ["reconnect", "safe_reentry", "stall"] {
        assert!(s["events"][event].as_u64().unwrap() >= 1, "{event}: {s}");
    }
    let shown = stderr
        .lines()
        .filter(|l| l.starts_with("step ") && l.contains("  events "))
        .count();
    assert!(shown >= 3, "{stderr}");
    assert!(stderr.contains("events reconnect"), "{stderr}");
    drop(emulator);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_battery_already_low_stops_before_the_first_step_and_0_turns_the_stop_off() {
    let dir = scratch("hil-flat");
    let (emulator, config) = emulated_robot(
        &dir,
        &["--battery-percent", "5"],
        3,
        "min_battery_percent = 20",
    );
    let out = dir.join("out");
    let o = robot_run(&dir, &config, &out, Duration::from_secs(60));
    stopped_by_low_battery(&o, "5 % left");
    let s = summary(&out);
    assert_eq!(
        (&s["ended"], &s["steps"]),
        (&"low battery".into(), &0.into())
    );
    assert_eq!(s["battery"]["min_percent"], 20.0, "{s}");
    assert!(log_lines(&out).is_empty());
    // Nothing to draw: no picture, and no old one left.
    assert!(!out.join("report.png").exists());
    let status = emulator.line_after(emulator.count(), 2);
    assert!(status.contains("wheels 0/0"), "{status}");
    // goto too: no step taken, nothing logged.
    let log = dir.join("goto.jsonl");
    let o = robot_goto(&dir, &config, &log, Duration::from_secs(60));
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{stderr}");
    assert!(
        stderr.contains("5 % left") && stderr.contains("= 20"),
        "{stderr}"
    );
    assert_low_battery_message(&stderr);
    assert!(!stderr.lines().any(|l| l.starts_with("step ")), "{stderr}");
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "");

    // 0: the same robot drives its steps.
    let config = robot_config(&dir, &emulator.link, 3, "min_battery_percent = 0");
    let o = robot_run(&dir, &config, &out, Duration::from_secs(60));
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = summary(&out);
    assert_eq!((&s["ended"], &s["steps"]), (&"done".into(), &3.into()));
    assert!(out.join("report.png").is_file());
    drop(emulator);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_emulator_refuses_a_battery_that_is_not_a_percentage() {
    for bad in ["101", "-1", "nan"] {
        let o = vmsr()
            .args(["create2", "emulate", "--battery-percent", bad])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", text(&o.stderr));
        assert!(
            text(&o.stderr).contains("battery-percent"),
            "{}",
            text(&o.stderr)
        );
    }
}

#[test]
fn the_clean_button_over_hil_stops_the_run_with_status_6_and_a_summary() {
    let dir = scratch("hil-clean");
    // 20 emulated seconds (5 s at 4x) is a dozen steps in, well after the driver has
    // connected even on a busy machine (a press before it streams would go unseen).
    let (emulator, config) = emulated_robot(&dir, &["--press-clean-at", "20"], 400, "");
    let out = dir.join("out");
    let o = robot_run(&dir, &config, &out, Duration::from_secs(120));
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(6), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.contains("Clean button"))
        .unwrap_or_else(|| panic!("no stop-button message: {stderr}"));
    assert!(
        line.starts_with("stopped at the robot: ") && line.contains("Passive"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("error:"),
        "the stop button is a requested stop, not an error: {stderr}"
    );
    let s = summary(&out);
    assert_eq!(s["ended"], "stop button", "{s}");
    assert_eq!(s["exit_status"], 6, "{s}");
    let steps = log_lines(&out).len();
    assert_eq!(s["steps"].as_u64().unwrap() as usize, steps, "{s}");
    assert!((1..400).contains(&steps), "{s}");
    emulator.assert_stopped_and_passive();
    // The driver waited for the button to come up before leaving the robot in Passive.
    let released = emulator.any(|l| l.contains("Clean button released"));
    assert!(released, "the emulator released the button");
    drop(emulator);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_time_cap_ends_a_run_cleanly_and_says_so() {
    let dir = scratch("time-cap");
    let out = dir.join("out");
    // A cap no simulated run reaches: the run is unchanged, and the summary names the cap.
    let o = sim_run(&dir, &out, 5, &["--max-minutes", "60"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = summary(&out);
    assert_eq!(
        (s["ended"].as_str(), s["steps"].as_u64()),
        (Some("done"), Some(5))
    );
    assert_eq!(s["max_minutes"], 60.0, "{s}");
    // A cap of 0.6 ms, passed long before 400 simulated steps are done: it ends cleanly,
    // status 0, `ended: "time cap"` (on a slow machine even before the first step).
    let o = sim_run(&dir, &out, 400, &["--max-minutes", "0.00001"]);
    let stderr = text(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        text(&o.stdout).contains("(the time cap was reached)"),
        "{}",
        text(&o.stdout)
    );
    let s = summary(&out);
    assert_eq!(s["ended"], "time cap", "{s}");
    assert_eq!(s["exit_status"], 0, "{s}");
    let steps = s["steps"].as_u64().unwrap();
    assert!(steps < 400, "{s}");
    assert_eq!(log_lines(&out).len() as u64, steps);
    for bad in ["0", "-1", "nan", "100000"] {
        let o = sim_run(&dir, &dir.join("bad"), 5, &["--max-minutes", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(
            text(&o.stderr).contains("--max-minutes"),
            "{}",
            text(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn goto_a_region_of_a_ros_map_on_a_robot_whose_odometry_starts_on_it() {
    use vmsr_runtime::map::rosmap;
    let dir = scratch("area-map");
    // The robot's building as a ROS map, and the emulator driving in the same building.
    let o = vmsr()
        .args(["sim", "export-map", "--building", "test", "--out"])
        .arg(dir.join("map"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let map_path = dir.join("map/test.yaml");
    let map = rosmap::load(&map_path).unwrap();
    let (sx, sy) = (9.625f32, 30.125f32);
    let start = map.region_at_point(sx, sy).unwrap().id;
    // A free point of another region of the map.
    let (cell, g) = (map.grid.cell_m(), &map.grid);
    let other = (0..g.height())
        .flat_map(|j| (0..g.width()).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (x, y) = (
                g.origin().0 + (i as f32 + 0.5) * cell,
                g.origin().1 + (j as f32 + 0.5) * cell,
            );
            (x, y)
        })
        .find(|&(x, y)| {
            map.disc_is_free(x, y, 0.2) && map.region_at_point(x, y).is_some_and(|r| r.id != start)
        })
        .expect("a second region");
    let (emulator, config) = emulated_robot(&dir, &["--start", "9.625,30.125,0"], 400, "");
    let goto = |at: (f32, f32), budget: &str| {
        let mut cmd = vmsr();
        cmd.args(["goto", "--json", "--budget", budget, "--config"])
            .arg(&config)
            .arg("--models")
            .arg(root().join("models/areagoal"))
            .arg("--map")
            .arg(&map_path)
            .args([
                "--start-x",
                "9.625",
                "--start-y",
                "30.125",
                "--start-heading",
                "0",
            ])
            .arg("--area-at")
            .arg(format!("{},{}", at.0, at.1))
            .current_dir(&dir);
        bounded(cmd, Duration::from_secs(120))
    };
    // Already inside: success with no step.
    let o = goto((sx, sy), "3");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
    assert_eq!(
        (s["success"].as_bool(), s["steps"].as_u64()),
        (Some(true), Some(0)),
        "{s}"
    );
    assert_eq!(
        (s["start"]["x"].as_f64(), s["start"]["y"].as_f64()),
        (Some(9.625), Some(30.125))
    );
    // Another region: a few steps on odometry from the map pose, the budget spent (status 3).
    let o = goto(other, "3");
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
    assert_eq!(s["steps"], 3, "{s}");
    assert!(s["final_distance_m"].as_f64().unwrap() > 0.0, "{s}");
    assert_eq!(s["area_at"]["x"].as_f64(), Some(f64::from(other.0)), "{s}");
    emulator.assert_stopped_and_passive();
    drop(emulator);
    // Without a map a real robot's world has no regions; a map's start must be free.
    let o = bounded(
        {
            let mut cmd = vmsr();
            cmd.args(["goto", "--area-at", "1,1", "--config"])
                .arg(&config)
                .arg("--models")
                .arg(root().join("models/areagoal"));
            cmd
        },
        Duration::from_secs(30),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o.stderr).contains("--map MAP"), "{}", text(&o.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}
