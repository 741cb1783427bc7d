//! `vmsr goto` and `vmsr eval goto` end to end with the tiny fixtures (32x24 images): the
//! simulator and the real driver on the emulator (HIL), the exit statuses, the summary, and
//! bad input refused by name.

use prost::Message;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tract_onnx::pb::ModelProto;

/// Exit status of a drive whose budget ran out (documented in `vmsr goto --help`).
const BUDGET_SPENT: i32 = 3;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn vmsr() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vmsr"));
    c.current_dir(root());
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-goto-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The `--json` summary of a drive that ended by reaching its goal or spending its budget
/// (status 0 or 3; anything else fails the test).
fn finished(out: &Output) -> serde_json::Value {
    let (stdout, stderr) = text(out);
    let code = out.status.code();
    assert!(
        code == Some(0) || code == Some(BUDGET_SPENT),
        "{code:?}\n{stdout}\n{stderr}"
    );
    serde_json::from_str(stdout.trim()).unwrap()
}

/// A config file from a shipped one, with the camera at the fixtures' 32x24.
fn config(dir: &Path, shipped: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut t = std::fs::read_to_string(root().join("firmware_config").join(shipped))
        .unwrap()
        .replace("width = 80", "width = 32")
        .replace("height = 60", "height = 24");
    for (from, to) in edits {
        t = t.replace(from, to);
    }
    let path = dir.join(shipped);
    std::fs::write(&path, t).unwrap();
    path
}

/// A model folder with the fixture π and `meta` as meta.onnx (edited by `edit`).
fn goal_models(dir: &Path, meta: &str, edit: impl FnOnce(&mut ModelProto)) -> PathBuf {
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    let tiny = root().join("tests/fixtures/tiny");
    std::fs::copy(tiny.join("subroutine.onnx"), models.join("subroutine.onnx")).unwrap();
    let mut proto = ModelProto::decode(&std::fs::read(tiny.join(meta)).unwrap()[..]).unwrap();
    edit(&mut proto);
    std::fs::write(models.join("meta.onnx"), proto.encode_to_vec()).unwrap();
    models
}

#[test]
fn goto_in_the_simulator_prints_the_summary_and_exits_by_outcome() {
    let dir = scratch("sim");
    let cfg = config(&dir, "sim.toml", &[]);
    let log = dir.join("run.jsonl");
    let run = |x: &str, extra: &[&str]| {
        vmsr()
            .args(["goto", "--models", "tests/fixtures/tiny", "--seed", "3"])
            .args(["--x", x, "--budget", "12", "--config"])
            .arg(&cfg)
            .args(extra)
            .output()
            .unwrap()
    };
    let far = run("3", &["--y", "-0.5", "--log", log.to_str().unwrap()]);
    let (stdout, stderr) = text(&far);
    let code = far.status.code();
    assert!(
        code == Some(0) || code == Some(BUDGET_SPENT),
        "{code:?}\n{stdout}\n{stderr}"
    );
    assert!(
        stdout.contains("success: ")
            && stdout.contains("final distance to the goal")
            && stdout.contains("collisions"),
        "{stdout}"
    );
    let entries =
        vmsr_runtime::control::run_log::parse(&std::fs::read_to_string(&log).unwrap()).unwrap();
    assert!(!entries.is_empty() && entries.len() <= 12);
    assert!(entries.iter().all(|e| e.goal.is_some()));
    if code == Some(BUDGET_SPENT) {
        assert!(stdout.contains("success: no, steps 12 of 12"), "{stdout}");
    }
    // The same seed drives the same way.
    let again = run("3", &["--json"]);
    let first = run("3", &["--json"]);
    let (a, b) = (text(&again).0, text(&first).0);
    let parse = |s: &str| {
        let mut v: serde_json::Value = serde_json::from_str(s.trim()).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    assert_eq!(parse(&a), parse(&b));
    let summary = parse(&a);
    assert_eq!(summary["backend"], "sim");
    assert_eq!(summary["budget"], 12);
    assert_eq!(summary["success"], summary["steps"].as_u64().unwrap() < 12);
    // A goal within the radius of the start is reached at once.
    let near = run("0.2", &[]);
    assert_eq!(near.status.code(), Some(0), "{:?}", text(&near));
    assert!(text(&near).0.contains("success: yes, steps 0"));
    // A time cap passed long before 400 steps gives up as a spent budget does.
    let capped = vmsr()
        .args([
            "goto",
            "--models",
            "tests/fixtures/tiny",
            "--seed",
            "3",
            "--json",
        ])
        .args([
            "--x",
            "30",
            "--budget",
            "400",
            "--max-minutes",
            "0.00001",
            "--config",
        ])
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(
        capped.status.code(),
        Some(BUDGET_SPENT),
        "{:?}",
        text(&capped)
    );
    let summary = parse(&text(&capped).0);
    assert_eq!(summary["time_capped"], true, "{summary}");
    assert!(summary["steps"].as_u64().unwrap() < 400, "{summary}");
    // An explicit start pose that is not free is refused.
    let wall = run("1", &["--start-x", "-50", "--start-y", "0"]);
    assert_eq!(wall.status.code(), Some(1));
    assert!(text(&wall).1.contains("not free"), "{:?}", text(&wall));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn goto_on_the_emulator_with_the_real_driver() {
    let dir = scratch("hil");
    let cfg = config(
        &dir,
        "hil.toml",
        &[("time_scale = 4.0", "time_scale = 20.0")],
    );
    let out = vmsr()
        .args(["goto", "--models", "tests/fixtures/tiny", "--seed", "1"])
        .args(["--x", "1.5", "--budget", "10", "--json", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let summary = finished(&out);
    assert_eq!(summary["backend"], "hil");
    let steps = summary["steps"].as_u64().unwrap();
    assert!((1..=10).contains(&steps), "{summary}");
    assert!(summary["final_distance_m"].as_f64().unwrap() >= 0.0);
    // The goal is 1.5 m ahead of where odometry started.
    let (s, g) = (&summary["start"], &summary["goal"]);
    let d = (g["x"].as_f64().unwrap() - s["x"].as_f64().unwrap())
        .hypot(g["y"].as_f64().unwrap() - s["y"].as_f64().unwrap());
    assert!((d - 1.5).abs() < 1e-4, "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_goal_models_and_numbers_are_refused_clearly() {
    let dir = scratch("bad");
    let fail = |args: &[&str], models: &Path| {
        let out = vmsr()
            .args(["goto", "--x", "1"])
            .args(args)
            .arg("--models")
            .arg(models)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{:?}", text(&out));
        text(&out).1
    };
    let tiny = root().join("tests/fixtures/tiny");
    // No meta.onnx: only π.
    let only_pi = dir.join("only-pi");
    std::fs::create_dir_all(&only_pi).unwrap();
    std::fs::copy(
        tiny.join("subroutine.onnx"),
        only_pi.join("subroutine.onnx"),
    )
    .unwrap();
    let e = fail(&[], &only_pi);
    assert!(e.contains("meta.onnx") && e.contains("cannot read"), "{e}");
    // α where μ should be.
    let wrong_role = goal_models(&dir.join("role"), "affordance.onnx", |_| {});
    let e = fail(&[], &wrong_role);
    assert!(e.contains("vmsr.role") && e.contains("\"meta\""), "{e}");
    // A meta-controller trained for AreaGoal.
    let area = goal_models(&dir.join("area"), "meta.onnx", |p| {
        for m in p.metadata_props.iter_mut() {
            if m.key == "vmsr.task" {
                m.value = "areagoal".into();
            }
        }
    });
    let e = fail(&[], &area);
    assert!(e.contains("areagoal") && e.contains("pointgoal"), "{e}");
    // Non-finite goals, and a missing folder.
    let out = vmsr()
        .args(["goto", "--models", "tests/fixtures/tiny", "--x", "inf"])
        .output()
        .unwrap();
    // A usage error, clap's exit status 2, refused before anything loads.
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out).1.contains("invalid value 'inf' for '--x") && text(&out).1.contains("finite"),
        "{:?}",
        text(&out)
    );
    let out = vmsr()
        .args([
            "goto",
            "--models",
            "tests/fixtures/tiny",
            "--x",
            "1",
            "--y",
            "NaN",
        ])
        .output()
        .unwrap();
    assert!(
        text(&out).1.contains("invalid value 'NaN' for '--y"),
        "{:?}",
        text(&out)
    );
    let e = fail(&[], Path::new("/nonexistent/pointgoal"));
    assert!(
        e.contains("/nonexistent/pointgoal") && e.contains("does not exist"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_models_inspects_a_goal_task_folder() {
    let dir = scratch("check");
    let models = goal_models(&dir, "meta.onnx", |_| {});
    let out = vmsr()
        .args(["check-models", "--runs", "3"])
        .arg(&models)
        .output()
        .unwrap();
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("role: meta") && stdout.contains("task: pointgoal"),
        "{stdout}"
    );
    assert!(
        stdout.contains("all 2 models satisfy contract 1"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_goto_runs_on_the_fixtures_and_is_deterministic() {
    let dir = scratch("eval");
    let run = |name: &str| {
        let json = dir.join(name);
        let out = vmsr()
            .args(["eval", "goto", "--models", "tests/fixtures/tiny"])
            .args(["--episodes", "12", "--envs", "4", "--seed", "5", "--json"])
            .arg(&json)
            .output()
            .unwrap();
        let (stdout, stderr) = text(&out);
        assert!(out.status.success(), "{stdout}\n{stderr}");
        assert!(
            stdout.contains("| success rate |") && stdout.contains("| SPL |"),
            "{stdout}"
        );
        std::fs::read_to_string(json).unwrap()
    };
    let (a, b) = (run("a.json"), run("b.json"));
    assert_eq!(a, b, "same seed, same bytes");
    let v: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(v["per_episode"].as_array().unwrap().len(), 12);
    assert_eq!(v["summary"]["episodes"], 12);
    let rate = v["summary"]["success_rate"]["mean"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    for e in v["per_episode"].as_array().unwrap() {
        let steps = e["steps"].as_u64().unwrap();
        assert!((1..=50).contains(&steps), "{e}");
        assert_eq!(
            e["success"].as_bool().unwrap(),
            steps < 50 || e["spl"].as_f64().unwrap() > 0.0
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn goto_an_area_in_the_simulator_and_over_the_emulator_and_refused_elsewhere() {
    let dir = scratch("area");
    let area = root().join("models/areagoal");
    let goto = |cfg: &Path, extra: &[&str]| {
        vmsr()
            .args([
                "goto", "--area", "washroom", "--seed", "2", "--json", "--config",
            ])
            .arg(cfg)
            .args(extra)
            .output()
            .unwrap()
    };
    let sim = config(&dir, "sim.toml", &[]);
    let out = goto(&sim, &[]);
    let summary = finished(&out);
    assert_eq!(
        (summary["area"].as_str(), summary["budget"].as_u64()),
        (Some("washroom"), Some(100))
    );
    let steps = summary["steps"].as_u64().unwrap();
    let left = summary["final_distance_m"].as_f64().unwrap();
    // Success is being inside a washroom: no distance left; else the budget was spent.
    if summary["success"] == true {
        assert_eq!(left, 0.0, "{summary}");
        assert!(steps <= 100);
    } else {
        assert!(left > 0.0 && steps == 100, "{summary}");
    }
    assert!(
        summary.get("goal").is_none(),
        "an area has no goal point: {summary}"
    );
    // The same seed drives the same way.
    let again: serde_json::Value = serde_json::from_str(text(&goto(&sim, &[])).0.trim()).unwrap();
    assert_eq!(
        (&again["steps"], &again["end"]),
        (&summary["steps"], &summary["end"])
    );
    // Over the emulator, a few steps.
    let hil = config(
        &dir,
        "hil.toml",
        &[("time_scale = 4.0", "time_scale = 20.0")],
    );
    let out = goto(&hil, &["--budget", "4"]);
    let summary = finished(&out);
    assert_eq!(summary["backend"], "hil");
    assert!(
        (1..=4).contains(&summary["steps"].as_u64().unwrap()),
        "{summary}"
    );
    // PointGoal models for an area, AreaGoal models for a point: refused by name.
    let e = text(&goto(&sim, &["--models", "models/pointgoal"])).1;
    assert!(e.contains("\"pointgoal\"") && e.contains("--area"), "{e}");
    let out = vmsr()
        .args(["goto", "--x", "1", "--models"])
        .arg(&area)
        .arg("--config")
        .arg(&sim)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).1.contains("\"areagoal\""), "{:?}", text(&out));
    // --x and --area together, and neither: usage errors.
    let both = vmsr()
        .args(["goto", "--area", "washroom", "--x", "1"])
        .output()
        .unwrap();
    assert_eq!(both.status.code(), Some(2));
    let neither = vmsr().args(["goto"]).output().unwrap();
    assert_eq!(neither.status.code(), Some(2));
    // A real robot's world has no regions here.
    let robot = config(&dir, "create2.toml", &[]);
    let e = text(&goto(&robot, &[])).1;
    assert!(
        e.contains("an area goal needs a world") && e.contains("--map MAP"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
