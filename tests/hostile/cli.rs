//! The command line: counts bounded before anything is sized by them, floats finite and in
//! range, nonsense refused rather than corrected, a start the robot cannot occupy refused,
//! and every cause said once.

use crate::harness::{repo, vmsr, Scratch};

/// `explore` with the shipped simulator config and models, writing to `out`, then `more`.
fn explore(out: &std::path::Path, more: &[&str]) -> Vec<String> {
    let root = repo();
    let paths = [
        ("--config", root.join("firmware_config/sim.toml")),
        ("--models", root.join("models")),
        ("--out", out.to_owned()),
    ];
    let mut args = vec!["explore".to_string()];
    for (flag, path) in paths {
        args.extend([flag.to_string(), path.display().to_string()]);
    }
    args.extend(more.iter().map(|s| s.to_string()));
    args
}

fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

#[test]
fn counts_that_would_size_allocations_are_refused_before_anything_runs() {
    let root = repo();
    for (args, name) in [
        (&["explore", "--steps", "4294967295"][..], "--steps"),
        (&["explore", "--steps", "0"][..], "--steps"),
        (&["run", "--steps", "4294967295"][..], "--steps"),
        (
            &["goto", "--x", "1", "--budget", "4294967295"][..],
            "--budget",
        ),
        (
            &["eval", "goto", "--episodes", "18446744073709551615"][..],
            "--episodes",
        ),
        (&["eval", "goto", "--envs", "100000"][..], "--envs"),
        (&["eval", "explore", "--starts", "0"][..], "--starts"),
        (
            &["eval", "explore", "--rollouts", "100000000"][..],
            "--rollouts",
        ),
        (&["eval", "explore", "--jobs", "100000"][..], "--jobs"),
        (
            &["eval", "explore", "--consistency-steps", "0"][..],
            "--consistency-steps",
        ),
        (
            &["eval", "explore", "--consistency-rollouts", "1"][..],
            "--consistency-rollouts",
        ),
        (
            &["sim", "view", "--out", "o", "--width", "100000"][..],
            "--width",
        ),
        (
            &["bench", "sim", "--poses", "18446744073709551615"][..],
            "--poses",
        ),
        (&["bench", "env", "--envs", "0"][..], "--envs"),
    ] {
        let out = vmsr(&root, args);
        out.refused(&[name]);
        assert!(
            out.elapsed.as_secs() < 10,
            "{args:?} took {:?}",
            out.elapsed
        );
    }
}

#[test]
fn floats_must_be_finite_and_in_range() {
    let root = repo();
    for (args, name) in [
        (&["goto", "--x", "1e30"][..], "--x"),
        (&["goto", "--x", "nan"][..], "--x"),
        (&["goto", "--x", "1", "--y", "inf"][..], "--y"),
        (&["goto", "--x", "1", "--radius", "0"][..], "--radius"),
        (
            &["goto", "--x", "1", "--start-heading", "nan"][..],
            "--start-heading",
        ),
        (
            &["sim", "view", "--out", "o", "--heading", "nan"][..],
            "--heading",
        ),
        (
            &["sim", "view", "--out", "o", "--x", "1e39", "--y", "1"][..],
            "--x",
        ),
        (
            &["eval", "explore", "--entropy-spacing=-1"][..],
            "--entropy-spacing",
        ),
        (
            &["eval", "explore", "--entropy-spacing", "0.000001"][..],
            "--entropy-spacing",
        ),
        (&["bench", "sim", "--seconds", "nan"][..], "--seconds"),
        (
            &[
                "dataset",
                "walks",
                "--clips",
                "1",
                "--out",
                "o",
                "--approach-rate",
                "nan",
            ][..],
            "--approach-rate",
        ),
        (
            &[
                "dataset",
                "walks",
                "--clips",
                "1",
                "--out",
                "o",
                "--approach-rate",
                "1.5",
            ][..],
            "--approach-rate",
        ),
    ] {
        vmsr(&root, args).refused(&[name]);
    }
    // Nothing was written for the refused views.
    assert!(!root.join("o").exists());
}

/// A floor whose only free space is a corridor 30 cm wide and 10 m long: the map loads, but
/// the robot's disc (0.18 m radius) fits nowhere, so there is no start to explore from.
fn too_narrow_map(dir: &Scratch) -> std::path::PathBuf {
    let (w, h) = (220usize, 20usize);
    let mut px = vec![0u8; w * h];
    for r in 7..13 {
        for c in 10..210 {
            px[r * w + c] = 254;
        }
    }
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend_from_slice(&px);
    dir.write("narrow.pgm", pgm);
    dir.write(
        "narrow.yaml",
        "image: narrow.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
}

#[test]
fn a_start_the_robot_cannot_occupy_is_an_error() {
    let dir = Scratch::new("narrow");
    let map = too_narrow_map(&dir);
    let out = dir.path("out");
    let args = explore(&out, &["--map", map.to_str().unwrap()]);
    vmsr(&dir.0, &strs(&args)).refused(&["building `narrow`", "no free place fits a robot disc"]);
    assert!(!out.exists(), "a refused explore left {}", out.display());
}

#[test]
fn each_cause_is_said_once() {
    let dir = Scratch::new("causes");
    let out = vmsr(&dir.0, &["explore", "--config", "missing.toml"]);
    out.refused(&["missing.toml"]).says_each_cause_once();
    let out = vmsr(&dir.0, &["check-models", "no-such-folder"]);
    out.refused(&["no-such-folder"]).says_each_cause_once();
}

#[test]
fn an_output_folder_that_is_an_input_is_refused() {
    let root = repo();
    let before = std::fs::read_dir(root.join("models")).unwrap().count();
    vmsr(&root, &["explore", "--steps", "3", "--out", "models"]).refused(&["--out", "models"]);
    vmsr(
        &root,
        &[
            "eval",
            "explore",
            "--starts",
            "1",
            "--json",
            "models/subroutine.onnx",
        ],
    )
    .refused(&["--json", "subroutine.onnx"]);
    assert_eq!(
        std::fs::read_dir(root.join("models")).unwrap().count(),
        before
    );
}

#[test]
fn an_interrupted_rerun_leaves_no_earlier_summary_beside_its_log() {
    let dir = Scratch::new("rerun");
    let out = dir.path("run");
    vmsr(&dir.0, &strs(&explore(&out, &["--steps", "3"]))).succeeded();
    assert!(out.join("summary.json").exists());
    // A long re-run, killed once its log has started.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .args(explore(&out, &["--steps", "1000000"]))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while out.join("summary.json").exists() && started.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !out.join("summary.json").exists() && !out.join("trajectory.png").exists(),
        "the killed re-run left the first run's results beside its own log"
    );
    assert!(out.join("run.jsonl").exists());
}

/// Runs `vmsr ARGS` with its standard output a pipe whose reader is already gone.
fn with_closed_stdout(dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .args(args)
        .current_dir(dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    child.wait_with_output().unwrap()
}

#[test]
fn a_closed_pipe_on_standard_output_is_an_error_not_a_panic() {
    let dir = Scratch::new("pipe");
    let models = repo().join("models");
    let explore = explore(&dir.path("run"), &["--steps", "2"]);
    for args in [
        vec!["sim", "list"],
        strs(&explore),
        vec!["check-models", models.to_str().unwrap(), "--runs", "1"],
    ] {
        let o = with_closed_stdout(&dir.0, &args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains("cannot write to standard output") && !stderr.contains("panicked"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn bad_option_values_are_usage_errors_with_status_2() {
    let root = repo();
    for (args, name) in [
        (&["create2", "emulate", "--start", "1,2"][..], "--start"),
        (&["create2", "emulate", "--start", "1,2,nan"][..], "--start"),
        (&["bench", "create2", "--seconds", "0"][..], "--seconds"),
        (&["bench", "create2", "--seconds", "1e9"][..], "--seconds"),
        (&["bench", "create2", "--soak-s", "nan"][..], "--soak-s"),
        (&["bench", "env", "--task", "bogus"][..], "--task"),
        (&["bench", "env", "--scoring", "bogus"][..], "--scoring"),
        (&["bench", "sim", "--seconds", "601"][..], "--seconds"),
        (&["goto", "--x", "1", "--radius", "1e308"][..], "too large"),
    ] {
        let out = vmsr(&root, args);
        out.refused(&[name]);
        assert_eq!(out.code, Some(2), "{args:?}: {}", out.stderr);
    }
}
