//! `vmsr explore` end to end with the tiny fixture models: it writes the run log, the
//! trajectory picture and the summary where it says, and refuses bad input by name.

use std::path::PathBuf;
use std::process::Command;

fn vmsr() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vmsr"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-explore-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn explore_writes_log_picture_and_summary() {
    let out = scratch("ok");
    let result = vmsr()
        .args([
            "explore",
            "--models",
            "tests/fixtures/tiny",
            "--steps",
            "7",
            "--seed",
            "5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        result.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    assert!(
        stdout.contains("collision rate") && stdout.contains("ADT"),
        "{stdout}"
    );
    assert!(
        stdout.contains(&out.display().to_string()),
        "prints the folder: {stdout}"
    );
    let log = std::fs::read_to_string(out.join("run.jsonl")).unwrap();
    let entries = vmsr_runtime::control::run_log::parse(&log).unwrap();
    assert_eq!(entries.len(), 7);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["seed"], 5);
    assert_eq!(summary["metrics"]["steps"], 7);
    assert!(summary["metrics"]["adt_m"].as_f64().unwrap() > 0.0);
    let png = image::open(out.join("trajectory.png")).unwrap();
    assert!(png.width() > 100);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn missing_model_folder_is_a_clear_error() {
    let result = vmsr()
        .args(["explore", "--models", "/nonexistent/models", "--steps", "2"])
        .output()
        .unwrap();
    assert!(!result.status.success());
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(
        err.contains("/nonexistent/models") && err.contains("does not exist"),
        "{err}"
    );
}

#[test]
fn bad_config_is_refused_by_key() {
    let dir = scratch("config");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("firmware_config/sim.toml"),
    )
    .unwrap()
    .replace("step_m = 0.40", "step_m = -3");
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let result = vmsr()
        .args(["explore", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!result.status.success());
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(
        err.contains("robot.step_m") && err.contains("bad.toml"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_building_is_refused() {
    let result = vmsr()
        .args([
            "explore",
            "--models",
            "tests/fixtures/tiny",
            "--building",
            "atlantis",
        ])
        .output()
        .unwrap();
    assert!(!result.status.success());
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(err.contains("atlantis"), "{err}");
}

#[test]
fn explores_a_ros_map() {
    let dir = scratch("map");
    std::fs::create_dir_all(&dir).unwrap();
    // A 6 m x 4 m room (5 cm cells) with a wall border, as a binary PGM.
    let (w, h) = (120usize, 80usize);
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    for j in 0..h {
        for i in 0..w {
            let wall = i < 2 || j < 2 || i >= w - 2 || j >= h - 2;
            pgm.push(if wall { 0 } else { 254 });
        }
    }
    std::fs::write(dir.join("room.pgm"), pgm).unwrap();
    std::fs::write(
        dir.join("room.yaml"),
        "image: room.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let out = dir.join("run");
    let result = vmsr()
        .args([
            "explore",
            "--models",
            "tests/fixtures/tiny",
            "--steps",
            "5",
            "--map",
        ])
        .arg(dir.join("room.yaml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    assert!(out.join("trajectory.png").is_file());
    let missing = vmsr()
        .args([
            "explore",
            "--models",
            "tests/fixtures/tiny",
            "--map",
            "/nonexistent/map.yaml",
        ])
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/map.yaml"));
    let _ = std::fs::remove_dir_all(&dir);
}
