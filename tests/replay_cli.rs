//! `vmsr run --record-frames` and `vmsr replay`, as a deployer runs them: a simulated run keeps
//! its frames, a replay with the same models decides exactly as the run did, one with other
//! models reports where and how much they differ, and what is not a recorded run is refused.

use std::path::{Path, PathBuf};
use std::process::Output;

#[path = "support/hil.rs"]
mod hil;
use hil::{root, vmsr};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-replay-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn sim_run(out: &Path, extra: &[&str]) -> Output {
    vmsr()
        .args(["run", "--quiet", "--steps", "30", "--seed", "5", "--config"])
        .arg(root().join("firmware_config/sim.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn replay(run: &Path, models: &Path, json: &Path) -> Output {
    vmsr()
        .arg("replay")
        .arg(run)
        .arg("--models")
        .arg(models)
        .arg("--json")
        .arg(json)
        .output()
        .unwrap()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_replay_with_the_same_models_decides_as_the_run_did_and_others_show_where_they_differ() {
    let dir = scratch("same");
    let run = dir.join("run");
    let o = sim_run(&run, &["--record-frames"]);
    assert!(o.status.success(), "{:?}", text(&o));
    let frames: Vec<_> = std::fs::read_dir(run.join("frames")).unwrap().collect();
    assert_eq!(frames.len(), 30);
    assert!(run.join("frames/000029.png").is_file());
    let summary = read_json(&run.join("summary.json"));
    assert_eq!(summary["frames"], "frames");
    assert_eq!(summary["agent"]["z"], "affordance");

    let json = dir.join("same.json");
    let o = replay(&run, &root().join("models"), &json);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("same subroutine 30 of 30 (100.0 %), same action 30"),
        "{stdout}"
    );
    let r = read_json(&json);
    assert_eq!(
        r["totals"]["first_difference"],
        serde_json::Value::Null,
        "{r}"
    );
    assert_eq!(r["totals"]["action_probs_moved_max"], 0.0, "{r}");
    assert_eq!(r["steps"].as_array().unwrap().len(), 30);
    assert!(run.join("replay.png").is_file());

    // Other models: the same frames, decisions of their own, every step compared.
    let json = dir.join("tiny.json");
    let o = replay(&run, &root().join("tests/fixtures/tiny"), &json);
    assert!(o.status.success(), "{:?}", text(&o));
    let r = read_json(&json);
    let t = &r["totals"];
    assert_eq!(t["steps"], 30);
    assert!(t["action_probs_moved_max"].as_f64().unwrap() > 0.0, "{r}");
    assert!(t["first_difference"].is_u64(), "{r}");
    let step = &r["steps"][0];
    assert!(step["z"].is_array() && step["action"].is_array(), "{step}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn what_is_not_a_recorded_run_is_refused_and_nothing_is_lost() {
    let dir = scratch("bad");
    let run = dir.join("run");
    assert!(sim_run(&run, &["--record-frames"]).status.success());
    // A frame gone: named.
    std::fs::remove_file(run.join("frames/000007.png")).unwrap();
    let o = replay(&run, &root().join("models"), &dir.join("a.json"));
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("000007.png"), "{:?}", text(&o));
    assert!(!dir.join("a.json").exists(), "no half result");
    // A run into the same folder without --record-frames takes the old frames away with it:
    // they would replay as this run's.
    assert!(sim_run(&run, &[]).status.success());
    assert!(!run.join("frames").exists());
    let o = replay(&run, &root().join("models"), &dir.join("b.json"));
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("--record-frames"), "{:?}", text(&o));
    // Something in frames/ that a run did not write: the next run refuses and keeps it.
    std::fs::create_dir_all(run.join("frames")).unwrap();
    std::fs::write(run.join("frames/notes.txt"), "mine").unwrap();
    let o = sim_run(&run, &["--record-frames"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("notes.txt"), "{:?}", text(&o));
    assert_eq!(
        std::fs::read_to_string(run.join("frames/notes.txt")).unwrap(),
        "mine"
    );
    // Not a run folder.
    let o = replay(
        &dir.join("nothing"),
        &root().join("models"),
        &dir.join("c.json"),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("nothing"), "{:?}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_that_showed_pi_the_move_that_happened_replays_the_same_way() {
    let dir = scratch("happened");
    let config = dir.join("happened.toml");
    let text_in = std::fs::read_to_string(root().join("firmware_config/sim.toml")).unwrap();
    let models = root().join("models");
    let text_out = text_in
        .replace("prev_action = \"chosen\"", "prev_action = \"happened\"")
        .replace(
            "\"../models\"",
            &format!("{:?}", models.display().to_string()),
        );
    assert_ne!(text_in, text_out);
    std::fs::write(&config, text_out).unwrap();
    let run = dir.join("run");
    let o = vmsr()
        .args([
            "run",
            "--quiet",
            "--steps",
            "80",
            "--seed",
            "5",
            "--record-frames",
        ])
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{:?}", text(&o));
    let summary = read_json(&run.join("summary.json"));
    assert_eq!(summary["agent"]["prev_action"], "happened");
    assert!(
        summary["forward_collisions"].as_u64().unwrap() > 0,
        "the run must bump for the rule to matter: {summary}"
    );
    let json = dir.join("same.json");
    let o = replay(&run, &models, &json);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("same action 80"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}
