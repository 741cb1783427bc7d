//! Outputs made hostile (principles 5 and 6): an output path that is a FIFO or a symbolic link,
//! one that is an input (a model, a config, a map's image, through `..` or a folder not made
//! yet), fixed names in an output folder that are inputs kept there, a run log planted as a
//! link, a run that fails leaving an empty folder, and a log error without its file. Every
//! refusal leaves the scratch folder as it was; a re-run into its own output still works.

use crate::harness::{repo, vmsr, Scratch};
use std::path::Path;

// ---------------------------------------------------------------------------------------
// Makers

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(repo().join("tests/fixtures/tiny").join(name)).unwrap()
}

/// The tiny models in `s/dir`: the exploration ones and ψ, or a goal task's μ and π.
fn models(s: &Scratch, dir: &str, names: &[&str]) {
    for name in names {
        s.write(&format!("{dir}/{name}"), fixture(name));
    }
}

const EXPLORE_MODELS: &[&str] = &["inverse.onnx", "affordance.onnx", "subroutine.onnx"];
const GOAL_MODELS: &[&str] = &["meta.onnx", "subroutine.onnx"];

/// `firmware_config/NAME` with its model folder set to `models` (and any other edits); a
/// relative `models` is read from the folder the config is written to.
fn config(name: &str, models: &str, edits: &[(&str, &str)]) -> String {
    let text = std::fs::read_to_string(repo().join("firmware_config").join(name)).unwrap();
    let shipped = "models = \"../models\"";
    assert!(text.contains(shipped), "{name} has no `{shipped}`");
    let mut text = text.replace(shipped, &format!("models = \"{models}\""));
    for (from, to) in edits {
        assert!(text.contains(from), "{name} has no `{from}`");
        text = text.replace(from, to);
    }
    text
}

/// A u8 [3, 12, 16, 3] `.npy` video.
fn video() -> Vec<u8> {
    let dict = "{'descr': '|u1', 'fortran_order': False, 'shape': (3, 12, 16, 3), }";
    let mut header = dict.to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    bytes.extend((0..3 * 12 * 16 * 3).map(|i| (i % 251) as u8));
    bytes
}

/// A 4 m square room (walls around a free floor) as a grey PNG at `path`.
fn room_png(path: &Path) {
    let (w, h) = (80u32, 80u32);
    let img = image::GrayImage::from_fn(w, h, |x, y| {
        let wall = x < 3 || y < 3 || x >= w - 3 || y >= h - 3;
        image::Luma([if wall { 0 } else { 254 }])
    });
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    img.save_with_format(path, image::ImageFormat::Png).unwrap();
}

fn map_yaml(image: &str) -> String {
    format!("image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
}

fn fifo(path: &Path) {
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
}

fn symlink(target: &str, link: &Path) {
    if let Some(parent) = link.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::os::unix::fs::symlink(target, link).unwrap();
}

const EVAL_EXPLORE_SMALL: &[&str] = &[
    "--starts",
    "1",
    "--rollouts",
    "1",
    "--consistency-starts",
    "1",
    "--consistency-rollouts",
    "2",
    "--consistency-steps",
    "2",
    "--steps",
    "3",
    "--jobs",
    "1",
];

/// `vmsr ARGS EXTRA`.
fn with<'a>(args: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    args.iter().chain(extra).copied().collect()
}

/// A scratch folder with the video, exploration models in `m`, goal models in `pg`, a sim
/// config `c.toml` naming `m`, a room map `mm.yaml` + `room.png`, and a file to protect.
fn world(name: &str) -> Scratch {
    let s = Scratch::new(name);
    s.write("v.npy", video());
    models(&s, "m", EXPLORE_MODELS);
    models(&s, "pg", GOAL_MODELS);
    s.write("c.toml", config("sim.toml", "m", &[]));
    room_png(&s.path("room.png"));
    s.write("mm.yaml", map_yaml("room.png"));
    s.write("precious.txt", "not ours\n");
    s
}

// ---------------------------------------------------------------------------------------
// 1. An output that exists must be a regular file (a folder, for a folder output).

#[test]
fn p5_a_fifo_or_a_link_as_an_output_is_refused_not_replaced() {
    let s = world("out-kinds");
    fifo(&s.path("pipe"));
    symlink("precious.txt", &s.path("link.npy"));
    symlink("precious.txt", &s.path("link.json"));
    let before = s.snapshot();
    let label = ["label", "v.npy", "--models", "m"];
    let goto = ["goto", "--x", "1", "--config", "c.toml", "--models", "pg"];
    let eval_goto = [
        "eval",
        "goto",
        "--models",
        "pg",
        "--episodes",
        "1",
        "--envs",
        "1",
    ];
    let eval_explore = ["eval", "explore", "--config", "c.toml", "--map", "mm.yaml"];
    let explore = ["explore", "--config", "c.toml", "--steps", "3"];
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (with(&label, &["--out", "pipe"]), &["--out", "pipe", "FIFO"]),
        (
            with(&label, &["--out", "l.npy", "--probs", "pipe"]),
            &["--probs", "pipe", "FIFO"],
        ),
        (
            with(&label, &["--out", "link.npy"]),
            &["--out", "link.npy", "symbolic link"],
        ),
        (
            with(&eval_goto, &["--json", "pipe"]),
            &["--json", "pipe", "FIFO"],
        ),
        (
            with(&eval_goto, &["--json", "link.json"]),
            &["--json", "link.json", "symbolic link"],
        ),
        (
            with(
                &with(&eval_explore, EVAL_EXPLORE_SMALL),
                &["--out", "e", "--json", "pipe"],
            ),
            &["--json", "pipe", "FIFO"],
        ),
        // Opening a FIFO for writing would block until a reader came: refused before.
        (with(&goto, &["--log", "pipe"]), &["--log", "pipe", "FIFO"]),
        (
            with(&goto, &["--log", "link.json"]),
            &["--log", "link.json", "symbolic link"],
        ),
        (
            with(&explore, &["--out", "pipe"]),
            &["--out", "pipe", "FIFO"],
        ),
        (
            with(&explore, &["--out", "link.json"]),
            &["--out", "link.json", "symbolic link"],
        ),
        (
            vec!["sim", "view", "--config", "c.toml", "--out", "pipe"],
            &["--out", "pipe", "FIFO"],
        ),
    ];
    for (args, names) in &cases {
        vmsr(&s.0, args).refused(names);
        assert_eq!(
            s.snapshot(),
            before,
            "vmsr {}: changed files",
            args.join(" ")
        );
        assert!(!s.path("e").exists(), "vmsr {}: left e/", args.join(" "));
    }
    let meta = std::fs::symlink_metadata(s.path("pipe")).unwrap();
    assert!(std::os::unix::fs::FileTypeExt::is_fifo(&meta.file_type()));
}

// ---------------------------------------------------------------------------------------
// 2. An output that is one of the inputs (or inside an input folder) is refused.

#[test]
fn p5_an_output_that_is_a_model_config_or_map_image_is_refused() {
    let s = world("out-inputs");
    std::fs::create_dir_all(s.path("sub")).unwrap();
    let before = s.snapshot();
    let label = ["label", "v.npy", "--models", "m"];
    let goto = ["goto", "--x", "1", "--config", "c.toml", "--models", "pg"];
    let eval_goto = [
        "eval",
        "goto",
        "--models",
        "pg",
        "--episodes",
        "1",
        "--envs",
        "1",
    ];
    let eval_explore = with(
        &["eval", "explore", "--config", "c.toml", "--map", "mm.yaml"],
        EVAL_EXPLORE_SMALL,
    );
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (
            with(&label, &["--out", "m/inverse.onnx"]),
            &["--out", "m/inverse.onnx", "input"],
        ),
        (
            with(&label, &["--out", "l.npy", "--probs", "m/inverse.onnx"]),
            &["--probs", "m/inverse.onnx", "input"],
        ),
        (
            with(&label, &["--out", "m/labels.npy"]),
            &["--out", "m/labels.npy", "input"],
        ),
        (
            with(&eval_goto, &["--json", "pg/subroutine.onnx"]),
            &["--json", "pg/subroutine.onnx", "input"],
        ),
        (
            with(&eval_goto, &["--json", "pg/../pg/meta.onnx"]),
            &["--json", "pg/../pg/meta.onnx", "input"],
        ),
        // Through a folder that does not exist yet (it would be made, then `..` taken).
        (
            with(&eval_goto, &["--json", "new/../pg/meta.onnx"]),
            &["--json", "new/../pg/meta.onnx", "input"],
        ),
        (
            with(&goto, &["--log", "pg/meta.onnx"]),
            &["--log", "pg/meta.onnx", "input"],
        ),
        (
            with(&goto, &["--log", "c.toml"]),
            &["--log", "c.toml", "input"],
        ),
        (
            with(&goto, &["--log", "./sub/../c.toml"]),
            &["--log", "c.toml", "input"],
        ),
        (
            with(&eval_explore, &["--out", "e", "--json", "room.png"]),
            &["--json", "room.png", "input"],
        ),
        (
            with(&eval_explore, &["--out", "e", "--json", "mm.yaml"]),
            &["--json", "mm.yaml", "input"],
        ),
        (
            with(&eval_explore, &["--out", "m"]),
            &["--out", "m", "input"],
        ),
    ];
    for (args, names) in &cases {
        vmsr(&s.0, args).refused(names);
        assert_eq!(
            s.snapshot(),
            before,
            "vmsr {}: changed files",
            args.join(" ")
        );
        for left in ["e", "new"] {
            assert!(
                !s.path(left).exists(),
                "vmsr {}: left {left}",
                args.join(" ")
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// 3. The fixed names a command writes into its folder are checked against the inputs
//    before anything is written or removed.

#[test]
fn p5_fixed_names_in_an_output_folder_are_never_inputs_kept_there() {
    let s = world("out-names");
    // Written one folder down, so `m` is `../m` from there.
    let sim = config("sim.toml", "../m", &[]);
    s.write("out1/summary.json", &sim);
    s.write("out4/summary.json", &sim);
    s.write("sv2/first-person.png", &sim);
    s.write("ev/table.md", &sim);
    s.write("out2/run.jsonl", map_yaml("room.png"));
    room_png(&s.path("out2/room.png"));
    s.write("out3/m.yaml", map_yaml("trajectory.png"));
    room_png(&s.path("out3/trajectory.png"));
    s.write("sv1/m.yaml", map_yaml("topdown.png"));
    room_png(&s.path("sv1/topdown.png"));
    s.write("ev2/m.yaml", map_yaml("coverage-random.png"));
    room_png(&s.path("ev2/coverage-random.png"));
    // An earlier run's result beside them: not removed either when the run is refused.
    s.write("out1/trajectory.png", "earlier");
    let before = s.snapshot();
    let explore = ["explore", "--steps", "3"];
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (
            with(
                &explore,
                &["--config", "out1/summary.json", "--out", "out1"],
            ),
            &["out1/summary.json", "input"],
        ),
        (
            vec![
                "run",
                "--steps",
                "3",
                "--config",
                "out4/summary.json",
                "--out",
                "out4",
            ],
            &["out4/summary.json", "input"],
        ),
        (
            with(
                &explore,
                &[
                    "--config",
                    "c.toml",
                    "--map",
                    "out2/run.jsonl",
                    "--out",
                    "out2",
                ],
            ),
            &["out2/run.jsonl", "input"],
        ),
        (
            with(
                &explore,
                &[
                    "--config",
                    "c.toml",
                    "--map",
                    "out3/m.yaml",
                    "--out",
                    "out3",
                ],
            ),
            &["out3/trajectory.png", "input"],
        ),
        (
            vec![
                "sim",
                "view",
                "--config",
                "c.toml",
                "--map",
                "sv1/m.yaml",
                "--out",
                "sv1",
            ],
            &["sv1/topdown.png", "input"],
        ),
        (
            vec![
                "sim",
                "view",
                "--config",
                "sv2/first-person.png",
                "--out",
                "sv2",
            ],
            &["sv2/first-person.png", "input"],
        ),
        (
            with(
                &with(
                    &["eval", "explore", "--config", "ev/table.md"],
                    EVAL_EXPLORE_SMALL,
                ),
                &["--out", "ev"],
            ),
            &["ev/table.md", "input"],
        ),
        (
            with(
                &with(
                    &[
                        "eval",
                        "explore",
                        "--config",
                        "c.toml",
                        "--map",
                        "ev2/m.yaml",
                    ],
                    EVAL_EXPLORE_SMALL,
                ),
                &["--out", "ev2"],
            ),
            &["ev2/coverage-random.png", "input"],
        ),
    ];
    for (args, names) in &cases {
        vmsr(&s.0, args).refused(names);
        assert_eq!(
            s.snapshot(),
            before,
            "vmsr {}: changed files",
            args.join(" ")
        );
    }
}

// ---------------------------------------------------------------------------------------
// 4. A run log planted as a link is not written through.

#[test]
fn p5_a_run_log_planted_as_a_link_is_not_written_through() {
    let s = world("out-log-link");
    symlink("../precious.txt", &s.path("sl/run.jsonl"));
    symlink("../precious.txt", &s.path("sr/run.jsonl"));
    // A dangling link: following it would make a file where we were not asked to.
    symlink("../made-here.txt", &s.path("sd/run.jsonl"));
    let before = s.snapshot();
    for (args, names) in [
        (
            vec![
                "explore", "--config", "c.toml", "--steps", "3", "--out", "sl",
            ],
            &["sl/run.jsonl", "symbolic link"][..],
        ),
        (
            vec!["run", "--config", "c.toml", "--steps", "3", "--out", "sr"],
            &["sr/run.jsonl", "symbolic link"][..],
        ),
        (
            vec![
                "explore", "--config", "c.toml", "--steps", "3", "--out", "sd",
            ],
            &["sd/run.jsonl", "symbolic link"][..],
        ),
    ] {
        vmsr(&s.0, &args).refused(names);
        assert_eq!(
            s.snapshot(),
            before,
            "vmsr {}: changed files",
            args.join(" ")
        );
    }
    assert!(!s.path("made-here.txt").exists());
    assert_eq!(
        std::fs::read(s.path("precious.txt")).unwrap(),
        b"not ours\n"
    );

    // Re-running into its own earlier output stays possible, and the log is a file.
    for _ in 0..2 {
        vmsr(
            &s.0,
            &[
                "explore", "--config", "c.toml", "--steps", "3", "--out", "o",
            ],
        )
        .succeeded();
        let meta = std::fs::symlink_metadata(s.path("o/run.jsonl")).unwrap();
        assert!(meta.is_file());
        assert!(s.path("o/summary.json").is_file() && s.path("o/trajectory.png").is_file());
    }
    let goto = [
        "goto", "--x", "0.4", "--budget", "3", "--config", "c.toml", "--models", "pg", "--log",
        "g.jsonl",
    ];
    for _ in 0..2 {
        let o = vmsr(&s.0, &goto);
        o.no_crash();
        assert!(matches!(o.code, Some(0) | Some(3)), "{}", o.stderr);
        assert!(std::fs::symlink_metadata(s.path("g.jsonl"))
            .unwrap()
            .is_file());
    }
}

// ---------------------------------------------------------------------------------------
// 5. A folder the command made is removed again if it fails before writing into it.

#[test]
fn p6_a_failed_run_leaves_no_empty_folder_behind() {
    let s = world("out-empty");
    s.write(
        "e7.toml",
        config(
            "sim.toml",
            "m",
            &[("building = \"test\"", "map = \"nope.yaml\"")],
        ),
    );
    s.write(
        "cam.toml",
        config(
            "create2.toml",
            "m",
            &[("program = \"ffmpeg\"", "program = \"vmsr-no-such-camera\"")],
        ),
    );
    let before = s.snapshot();
    for (args, names, made) in [
        (
            vec!["run", "--config", "e7.toml", "--steps", "3", "--out", "s7"],
            &["nope.yaml"][..],
            "s7",
        ),
        (
            vec![
                "run", "--config", "e7.toml", "--steps", "3", "--out", "a/b/c",
            ],
            &["nope.yaml"][..],
            "a",
        ),
        // The default folder, runs/run-create2-0, and runs/ above it.
        (
            vec!["run", "--config", "cam.toml", "--steps", "3"],
            &["vmsr-no-such-camera"][..],
            "runs",
        ),
        (
            vec![
                "explore", "--config", "e7.toml", "--steps", "3", "--out", "x7",
            ],
            &["nope.yaml"][..],
            "x7",
        ),
    ] {
        vmsr(&s.0, &args).refused(names);
        assert!(
            !s.path(made).exists(),
            "vmsr {}: left {made}/",
            args.join(" ")
        );
        assert_eq!(
            s.snapshot(),
            before,
            "vmsr {}: changed files",
            args.join(" ")
        );
    }
    // A folder that was there before stays, empty or not.
    std::fs::create_dir_all(s.path("kept")).unwrap();
    vmsr(
        &s.0,
        &[
            "run", "--config", "e7.toml", "--steps", "3", "--out", "kept",
        ],
    )
    .refused(&["nope.yaml"]);
    assert!(s.path("kept").is_dir());
}

// ---------------------------------------------------------------------------------------
// 6. A log that cannot be made or written names its file.

#[test]
fn p11_a_run_log_error_names_the_file() {
    let s = world("out-log-error");
    std::fs::create_dir_all(s.path("adir")).unwrap();
    let before = s.snapshot();
    let goto = ["goto", "--x", "1", "--config", "c.toml", "--models", "pg"];
    for (log, names) in [
        ("nodir/run.jsonl", &["nodir/run.jsonl", "run log"][..]),
        ("adir", &["--log", "adir", "folder"][..]),
        ("v.npy/run.jsonl", &["v.npy/run.jsonl"][..]),
    ] {
        let args = with(&goto, &["--log", log]);
        vmsr(&s.0, &args).refused(names).says_each_cause_once();
        assert_eq!(
            s.snapshot(),
            before,
            "vmsr {}: changed files",
            args.join(" ")
        );
    }
}
