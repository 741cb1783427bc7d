//! Relative paths in a config file are read from the config's own folder (the real file's,
//! through a symbolic link), not the working directory; a path given on the command line stays
//! relative to the working directory; a missing path is named as resolved.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh scratch folder, resolved (the temp folder may itself be a link).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-paths-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::canonicalize(&dir).unwrap()
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// `vmsr ARGS` in `dir`.
fn vmsr(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .args(args)
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The shipped simulator config with `[agent] models` (and `edits`) replaced.
fn sim_config(models: &str, edits: &[(&str, &str)]) -> String {
    let shipped = std::fs::read_to_string(root().join("firmware_config/sim.toml")).unwrap();
    let from = "models = \"../models\"";
    assert!(shipped.contains(from), "sim.toml has no `{from}`");
    let mut text = shipped.replace(from, &format!("models = {models:?}"));
    for (from, to) in edits {
        assert!(text.contains(from), "sim.toml has no `{from}`");
        text = text.replace(from, to);
    }
    text
}

/// A link to the shipped models at `at`.
fn models_link(at: &Path) {
    std::fs::create_dir_all(at.parent().unwrap()).unwrap();
    std::os::unix::fs::symlink(root().join("models"), at).unwrap();
}

#[test]
fn the_shipped_configs_work_from_another_working_directory() {
    let dir = scratch("shipped");
    let config = root().join("firmware_config/sim.toml");
    let out = vmsr(
        &dir,
        &[
            "run",
            "--steps",
            "2",
            "--out",
            "o",
            "--config",
            config.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    // `--out o` is the command line's: relative to the working directory.
    let summary = std::fs::read_to_string(dir.join("o/summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&summary).unwrap();
    let models = std::fs::canonicalize(root().join("models")).unwrap();
    assert_eq!(summary["models"], models.to_str().unwrap(), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_config_named_with_dot_or_through_a_link_reads_from_its_folder() {
    let dir = scratch("dot-link");
    // The models beside the real config's folder, none in the working directory.
    models_link(&dir.join("opt/models"));
    let real = dir.join("opt/conf/c.toml");
    write(&real, &sim_config("../models", &[]));
    std::fs::create_dir_all(dir.join("etc")).unwrap();
    std::os::unix::fs::symlink(&real, dir.join("etc/vmsr.toml")).unwrap();
    let work = dir.join("work");
    std::fs::create_dir_all(&work).unwrap();
    for (cwd, config) in [
        (&work, "../etc/vmsr.toml"),
        (&dir.join("opt/conf"), "./c.toml"),
        (&dir.join("opt/conf"), "c.toml"),
    ] {
        let out = vmsr(
            cwd,
            &["run", "--steps", "2", "--out", "o", "--config", config],
        );
        assert!(out.status.success(), "--config {config}: {}", stderr(&out));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vmsr run --steps 2 --out OUT --config CONFIG EXTRA` in `dir`.
fn run_two_steps(dir: &Path, out: &str, config: &str, extra: &[&str]) -> Output {
    let mut args = vec!["run", "--steps", "2", "--out", out, "--config", config];
    args.extend_from_slice(extra);
    vmsr(dir, &args)
}

/// A run refused with status 1, its error naming `path`.
fn assert_refused_naming(out: &Output, path: PathBuf) {
    assert_eq!(out.status.code(), Some(1), "{}", stderr(out));
    let err = stderr(out);
    assert!(err.contains(&path.display().to_string()), "{err}");
}

#[test]
fn a_missing_resolved_path_is_named_as_resolved() {
    let dir = scratch("missing");
    // `models` exists in the working directory, but the config reads its own folder's.
    models_link(&dir.join("models"));
    let sub = dir.join("sub");
    write(&sub.join("c.toml"), &sim_config("models", &[]));
    let out = run_two_steps(&dir, "o", "sub/c.toml", &[]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let err = stderr(&out);
    let wanted = sub.join("models");
    assert!(
        err.contains(&format!("model folder {} does not exist", wanted.display())),
        "{err}"
    );
    // --models on the command line is the working directory's and wins.
    let out = run_two_steps(&dir, "o", "sub/c.toml", &["--models", "models"]);
    assert!(out.status.success(), "{}", stderr(&out));

    // A map, named as resolved.
    write(
        &sub.join("m.toml"),
        &sim_config(
            "../models",
            &[("building = \"test\"", "map = \"maps/floor.yaml\"")],
        ),
    );
    assert_refused_naming(
        &run_two_steps(&dir, "o2", "sub/m.toml", &[]),
        sub.join("maps/floor.yaml"),
    );

    // A camera folder, named as resolved (the emulator's robot, so nothing real is driven).
    let hil = std::fs::read_to_string(root().join("firmware_config/hil.toml"))
        .unwrap()
        .replace(
            "source = { kind = \"sim\" }",
            "source = { kind = \"folder\", path = \"frames\" }",
        );
    assert!(hil.contains("\"frames\""), "{hil}");
    write(&sub.join("hil.toml"), &hil);
    assert_refused_naming(
        &run_two_steps(&dir, "o3", "sub/hil.toml", &[]),
        sub.join("frames"),
    );
    let _ = std::fs::remove_dir_all(&dir);
}
