//! `vmsr eval explore` end to end on a small ROS map with the tiny fixture models: it writes
//! the table, the JSON (byte-identical for any --jobs), the pictures and the consistency study,
//! and refuses bad input with a clear message and a non-zero exit.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn vmsr() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vmsr"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-eval-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 4 m x 3 m room with a pillar, as a ROS map (5 cm cells, P5 PGM).
fn room_map(dir: &Path) -> PathBuf {
    let (w, h) = (80usize, 60usize);
    let mut pixels = vec![254u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let border = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
            let pillar = (35..45).contains(&x) && (25..35).contains(&y);
            if border || pillar {
                pixels[y * w + x] = 0;
            }
        }
    }
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend_from_slice(&pixels);
    std::fs::write(dir.join("room.pgm"), pgm).unwrap();
    let yaml = dir.join("room.yaml");
    std::fs::write(
        &yaml,
        "image: room.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    yaml
}

fn eval(map: &Path, out: &Path, extra: &[&str]) -> Output {
    vmsr()
        .args([
            "eval",
            "explore",
            "--models",
            "tests/fixtures/tiny",
            "--map",
        ])
        .arg(map)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn small() -> Vec<&'static str> {
    vec![
        "--starts",
        "3",
        "--rollouts",
        "2",
        "--steps",
        "15",
        "--consistency-starts",
        "2",
        "--consistency-rollouts",
        "2",
        "--consistency-steps",
        "10",
    ]
}

#[test]
fn writes_table_json_pictures_and_consistency_deterministically() {
    let dir = scratch("ok");
    let map = room_map(&dir);
    let (a, b) = (dir.join("a"), dir.join("b"));
    let mut args = small();
    args.extend(["--jobs", "1"]);
    let first = eval(&map, &a, &args);
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        first.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&first.stderr)
    );
    for name in [
        "random",
        "forward-bias",
        "always-forward",
        "always-forward (paper code)",
        "subroutines (uniform z)",
        "subroutines (ours)",
    ] {
        assert!(stdout.contains(&format!("| {name} |")), "{stdout}");
    }
    assert!(stdout.contains(&a.display().to_string()), "{stdout}");
    let mut args = small();
    args.extend(["--jobs", "2", "--json"]);
    let json_copy = dir.join("copy.json");
    let json_copy_text = json_copy.display().to_string();
    args.push(&json_copy_text);
    let second = eval(&map, &b, &args);
    assert!(second.status.success());
    let ra = std::fs::read(a.join("results.json")).unwrap();
    assert_eq!(
        ra,
        std::fs::read(b.join("results.json")).unwrap(),
        "same bytes for any --jobs"
    );
    assert_eq!(ra, std::fs::read(&json_copy).unwrap());
    assert_eq!(
        std::fs::read(a.join("table.md")).unwrap(),
        std::fs::read(b.join("table.md")).unwrap()
    );
    let results: serde_json::Value = serde_json::from_slice(&ra).unwrap();
    assert_eq!(results["table"].as_array().unwrap().len(), 6);
    assert_eq!(results["starts"], 3);
    assert_eq!(results["protocol"], "paper-code", "the default protocol");
    assert_eq!(results["start_pool"], "rooms");
    let cells = results["horizon"]["traversable_cells"].as_u64().unwrap();
    assert_eq!(
        results["horizon"]["steps"].as_u64().unwrap(),
        (cells as f64).sqrt() as u64
    );
    assert_eq!(results["steps"], 15, "--steps overrides the horizon");
    assert!(results["table"][0]["max_distance_rollout_mean_m"].is_object());
    assert!(stdout.contains("horizon floor(sqrt("), "{stdout}");
    let adt = results["table"][5]["adt_m"]["mean"].as_f64().unwrap();
    assert!(adt > 0.0 && adt < 5.0, "{adt}");
    for png in [
        "coverage-random.png",
        "coverage-forward-bias.png",
        "coverage-always-forward.png",
        "coverage-subroutines-uniform-z.png",
        "coverage-subroutines-ours.png",
        "affordance-entropy.png",
    ] {
        let img = image::open(a.join(png)).unwrap();
        assert!(img.width() >= 600, "{png}");
    }
    let c = json(&a.join("consistency.json"));
    let same = c["consistency"]["same_subroutine_iou"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&same));
    // Also over one subroutine period (T = 3 for the fixture), with what each z does.
    let short = &c["consistency_one_subroutine"];
    assert_eq!(short["steps"], 3);
    assert_eq!(short["iou_matrix"].as_array().unwrap().len(), 4);
    let z0 = &short["per_subroutine"][0];
    assert_eq!(z0["moves_by_step"].as_array().unwrap().len(), 3);
    assert!(z0["mean_net_displacement_m"].as_f64().unwrap() >= 0.0);
    let places = c["affordance_entropy"]["by_place"].as_array().unwrap();
    assert!(places.iter().any(|p| p["class"] == "room"), "{places:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn succeeded(output: &Output) {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn refused(output: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "should fail: {stderr}");
    assert!(stderr.contains(needle), "expected `{needle}` in: {stderr}");
}

#[test]
fn without_a_subroutine_method_the_study_still_takes_the_models_period() {
    let dir = scratch("period");
    let map = room_map(&dir);
    let mut args = small();
    args.extend(["--methods", "always-forward-paper-code"]);
    succeeded(&eval(&map, &dir.join("out"), &args));
    let c = json(&dir.join("out/consistency.json"));
    assert_eq!(c["consistency_one_subroutine"]["steps"], 3);
    let results = json(&dir.join("out/results.json"));
    assert_eq!(results["table"][0]["method"], "always-forward (paper code)");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_paper_text_protocol_is_kept() {
    let dir = scratch("text");
    let map = room_map(&dir);
    let mut args = small();
    args.extend(["--protocol", "paper-text"]);
    succeeded(&eval(&map, &dir.join("out"), &args));
    let results = json(&dir.join("out/results.json"));
    assert_eq!(results["protocol"], "paper-text");
    assert_eq!(results["start_pool"], "any-free");
    assert!(results["table"][0]
        .get("max_distance_rollout_mean_m")
        .is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_refused_with_a_clear_message() {
    let dir = scratch("bad");
    let map = room_map(&dir);
    let out = dir.join("out");
    refused(
        &eval(&map, &out, &["--steps", "0"]),
        "invalid value '0' for '--steps",
    );
    refused(
        &eval(&map, &out, &["--rollouts", "0"]),
        "invalid value '0' for '--rollouts",
    );
    refused(
        &eval(&map, &out, &["--starts", "0"]),
        "invalid value '0' for '--starts",
    );
    refused(
        &eval(&map, &out, &["--starts", "100000"]),
        "fewer than the 100000",
    );
    let no_models = vmsr()
        .args([
            "eval",
            "explore",
            "--models",
            "/nonexistent/models",
            "--map",
        ])
        .arg(&map)
        .output()
        .unwrap();
    refused(&no_models, "/nonexistent/models");
    refused(&eval(&dir.join("missing.yaml"), &out, &[]), "missing.yaml");
    refused(
        &eval(&map, &out, &["--protocol", "paper-noise"]),
        "invalid value 'paper-noise'",
    );
    refused(
        &eval(&map, &out, &["--methods", "random,telepathy"]),
        "unknown method `telepathy`",
    );
    refused(
        &eval(
            &map,
            &out,
            &[
                "--methods",
                "diayn",
                "--baselines",
                "/nonexistent/baselines",
            ],
        ),
        "/nonexistent/baselines",
    );
    let _ = std::fs::remove_dir_all(&dir);
}
