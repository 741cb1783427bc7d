//! Datasets, manifests, labels and `.npy` files: hostile headers, manifests and paths for
//! `vmsr label` and `vmsr dataset`, each case named by the principle it tries.

use crate::harness::{repo, vmsr, Outcome, Scratch};
use std::path::{Path, PathBuf};

/// An `.npy` file with this header dictionary and data (format version `version`).
fn npy(version: (u8, u8), dict: &str, data: &[u8]) -> Vec<u8> {
    let mut out = b"\x93NUMPY".to_vec();
    out.extend([version.0, version.1]);
    // Pad so the data starts on a 64-byte boundary, as numpy does.
    let prefix = if version.0 == 1 { 10 } else { 12 };
    let mut dict = dict.to_string();
    while !(prefix + dict.len() + 1).is_multiple_of(64) {
        dict.push(' ');
    }
    dict.push('\n');
    if version.0 == 1 {
        out.extend((dict.len() as u16).to_le_bytes());
    } else {
        out.extend((dict.len() as u32).to_le_bytes());
    }
    out.extend(dict.as_bytes());
    out.extend(data);
    out
}

fn u8_header(shape: &str, fortran: bool) -> String {
    let order = if fortran { "True" } else { "False" };
    format!("{{'descr': '|u1', 'fortran_order': {order}, 'shape': {shape}, }}")
}

/// Frames that differ from one another (a little pattern per frame).
fn video_bytes(n: usize, h: usize, w: usize) -> Vec<u8> {
    (0..n * h * w * 3)
        .map(|i| ((i * 7 + i / (h * w * 3) * 31) % 251) as u8)
        .collect()
}

/// A well-formed three-frame 12x16 video, `.npy` version 1.0.
fn small_video() -> Vec<u8> {
    npy(
        (1, 0),
        &u8_header("(3, 12, 16, 3)", false),
        &video_bytes(3, 12, 16),
    )
}

/// `vmsr label ARGS --models <tiny fixtures>`.
fn label(dir: &Path, args: &[&str]) -> Outcome {
    let models = repo().join("tests/fixtures/tiny");
    let mut all = vec!["label"];
    all.extend_from_slice(args);
    let models = models.to_string_lossy().into_owned();
    all.extend(["--models", &models]);
    vmsr(dir, &all)
}

/// A small interact dataset in `dir/name`: 2 episodes of 2 steps, one per shard, 16x12.
fn small_dataset(dir: &Path, name: &str, extra: &[&str]) -> Outcome {
    let mut args = vec![
        "dataset",
        "interact",
        "--out",
        name,
        "--starts",
        "2",
        "--steps",
        "2",
        "--width",
        "16",
        "--height",
        "12",
        "--per-shard",
        "1",
        "--jobs",
        "1",
        "--quiet",
    ];
    // A flag in `extra` replaces the default given here.
    for flag in extra.iter().filter(|a| a.starts_with("--")) {
        if let Some(at) = args.iter().position(|a| a == flag) {
            if at > 2 && !args.get(at + 1).is_some_and(|v| v.starts_with("--")) {
                args.drain(at..at + 2);
            }
        }
    }
    args.extend_from_slice(extra);
    vmsr(dir, &args)
}

/// A manifest for a walks dataset of one shard, with `edit` applied to its JSON.
fn manifest(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut m = serde_json::json!({
        "format": "vmsr-dataset", "version": 1, "kind": "walks", "split": "train-video",
        "buildings": ["b"], "seed": 0, "image": {"height": 12, "width": 16},
        "steps": 2, "episodes": 1,
        "shards": [{"name": "shard-00000", "episodes": 1, "seed": 0}],
        "settings": {}, "software": "test"
    });
    edit(&mut m);
    m.to_string()
}

fn hidden_leftovers(s: &Scratch) -> Vec<PathBuf> {
    s.snapshot()
        .into_iter()
        .map(|(p, _)| p)
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with('.') || n.ends_with(".tmp") || n.ends_with(".partial")
        })
        .collect()
}

// 1. No allocation sized by untrusted input before it is checked.

#[test]
fn p1_counts_are_bounded_before_anything_is_made() {
    let s = Scratch::new("data-counts");
    s.write("v.npy", small_video());
    label(&s.0, &["v.npy", "--out", "l.npy", "--batch", "100000000"])
        .refused(&["--batch", "100000000"]);
    label(&s.0, &["v.npy", "--out", "l.npy", "--batch", "0"]).refused(&["--batch"]);
    for (flag, value) in [
        ("--jobs", "100000"),
        ("--starts", "18446744073709551615"),
        ("--starts", "0"),
        ("--steps", "4294967295"),
        ("--per-shard", "0"),
        ("--width", "100000"),
        ("--hfov", "nan"),
        ("--hfov", "1e39"),
    ] {
        small_dataset(&s.0, "d", &[flag, value]).refused(&[flag, value]);
    }
    // Each count is in range but an episode's frames would not fit in memory.
    vmsr(
        &s.0,
        &[
            "dataset", "walks", "--out", "w", "--clips", "1", "--len", "100000", "--width", "4096",
            "--height", "4096", "--quiet",
        ],
    )
    .refused(&["steps", "100000", "4096x4096"]);
    // Too many shards for the shard list.
    small_dataset(&s.0, "d", &["--starts", "10000000", "--per-shard", "1"]).refused(&["per-shard"]);
    assert!(
        !s.path("d").exists() && !s.path("w").exists(),
        "nothing made"
    );
}

#[test]
fn p1_a_huge_npy_shape_on_a_small_file_is_refused_without_allocating() {
    let s = Scratch::new("data-huge-npy");
    s.write(
        "huge.npy",
        npy(
            (1, 0),
            &u8_header("(100000, 100000, 100000, 3)", false),
            &[0; 64],
        ),
    );
    let r = label(&s.0, &["huge.npy", "--out", "l.npy"]);
    r.refused(&["huge.npy", "truncated"]);
    assert!(r.elapsed.as_secs() < 20, "took {:?}", r.elapsed);
    s.write(
        "overflow.npy",
        npy(
            (2, 0),
            &u8_header("(18446744073709551615, 18446744073709551615, 2, 3)", false),
            &[],
        ),
    );
    label(&s.0, &["overflow.npy", "--out", "l.npy"]).refused(&["overflow.npy", "shape"]);
    // A header length of 4 GB in a version 2.0 file.
    let mut long = b"\x93NUMPY\x02\x00".to_vec();
    long.extend(u32::MAX.to_le_bytes());
    s.write("long.npy", long);
    label(&s.0, &["long.npy", "--out", "l.npy"]).refused(&["long.npy", "header"]);
    assert!(!s.path("l.npy").exists());
}

#[test]
fn p1_a_fifo_or_device_given_as_a_file_is_refused_without_hanging() {
    let s = Scratch::new("data-fifo");
    let fifo = s.path("pipe.npy");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    label(&s.0, &["pipe.npy", "--out", "l.npy"]).refused(&["pipe.npy", "regular file"]);
    std::fs::create_dir_all(s.path("ds")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", s.path("ds/manifest.json")).unwrap();
    label(&s.0, &["ds", "--out", "l.npy"]).refused(&["manifest.json", "character device"]);
    std::fs::remove_file(s.path("ds/manifest.json")).unwrap();
    std::os::unix::fs::symlink(&fifo, s.path("ds/manifest.json")).unwrap();
    label(&s.0, &["ds", "--out", "l.npy"]).refused(&["manifest.json", "FIFO"]);
    // A FIFO named like an image in an image folder.
    std::fs::create_dir_all(s.path("imgs")).unwrap();
    image::RgbImage::new(16, 12)
        .save(s.path("imgs/a.png"))
        .unwrap();
    std::os::unix::fs::symlink(&fifo, s.path("imgs/b.png")).unwrap();
    label(&s.0, &["imgs", "--out", "l.npy"]).refused(&["b.png", "FIFO"]);
}

// 2. No panic on any input.

#[test]
fn p2_manifest_sizes_that_would_divide_by_zero_are_refused() {
    let s = Scratch::new("data-zero");
    s.write(
        "ds/shard-00000-frames.npy",
        npy((1, 0), &u8_header("(1, 3, 0, 16, 3)", false), &[]),
    );
    type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &[&str])> = vec![
        (
            Box::new(|m| m["image"]["height"] = 0.into()),
            &["image.height", "0"],
        ),
        (
            Box::new(|m| m["image"]["width"] = 0.into()),
            &["image.width"],
        ),
        (
            Box::new(|m| m["image"]["width"] = 1_000_000.into()),
            &["image.width", "1000000"],
        ),
        (Box::new(|m| m["steps"] = 0.into()), &["steps"]),
        (Box::new(|m| m["steps"] = (-1).into()), &["manifest.json"]),
        (
            Box::new(|m| m["shards"] = serde_json::json!([])),
            &["shards"],
        ),
        (
            Box::new(|m| {
                m["shards"][0]["episodes"] = 0.into();
                m["episodes"] = 0.into();
            }),
            &["shards[0].episodes"],
        ),
        (Box::new(|m| m["episodes"] = 5.into()), &["episodes", "5"]),
        (
            Box::new(|m| m["kind"] = "video".into()),
            &["manifest.json", "video"],
        ),
        (Box::new(|m| m["version"] = 2.into()), &["version 2"]),
    ];
    for (edit, names) in cases {
        s.write("ds/manifest.json", manifest(edit));
        label(&s.0, &["ds", "--out", "l.npy"]).refused(names);
    }
    // A video with a zero side.
    s.write(
        "z.npy",
        npy((1, 0), &u8_header("(2, 0, 16, 3)", false), &[]),
    );
    label(&s.0, &["z.npy", "--out", "l.npy"]).refused(&["z.npy", "[2, 0, 16, 3]"]);
    assert!(!s.path("l.npy").exists());
}

#[test]
fn p2_arbitrary_npy_bytes_never_panic() {
    let s = Scratch::new("data-garbage");
    let good = npy(
        (1, 0),
        &u8_header("(2, 12, 16, 3)", false),
        &video_bytes(2, 12, 16),
    );
    for (i, cut) in [0usize, 5, 8, 9, 11, 40, 127, 200].into_iter().enumerate() {
        let name = format!("cut{i}.npy");
        s.write(&name, &good[..cut.min(good.len())]);
        label(&s.0, &[&name, "--out", "l.npy"]).refused(&[&name]);
    }
    for (i, dict) in [
        "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 12, 16, 3), 'x': 1}",
        "{'descr': '|u1', 'fortran_order': False}",
        "{'descr': '|u1', 'fortran_order': 1, 'shape': (2, 12, 16, 3)}",
        "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 12, -16, 3)}",
        "{'descr': [('r', '|u1')], 'fortran_order': False, 'shape': (2, 12, 16, 3)}",
        "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 12, 16, 3)",
        "\u{e9}\u{e9}",
    ]
    .into_iter()
    .enumerate()
    {
        let name = format!("dict{i}.npy");
        s.write(&name, npy((1, 0), dict, &video_bytes(2, 12, 16)));
        label(&s.0, &[&name, "--out", "l.npy"]).refused(&[&name]);
    }
    assert!(!s.path("l.npy").exists());
}

// 3. Every header field honoured or refused.

#[test]
fn p3_npy_dtype_order_and_version_are_honoured_or_refused() {
    let s = Scratch::new("data-header");
    let (n, h, w) = (3, 12, 16);
    let c = video_bytes(n, h, w);
    s.write(
        "c.npy",
        npy((1, 0), &u8_header("(3, 12, 16, 3)", false), &c),
    );
    label(
        &s.0,
        &["c.npy", "--out", "c-labels.npy", "--probs", "c-probs.npy"],
    )
    .succeeded();
    // The same video in Fortran order (first axis fastest) labels the same.
    let mut f = vec![0u8; c.len()];
    for i in 0..n {
        for y in 0..h {
            for x in 0..w {
                for ch in 0..3 {
                    let ci = ((i * h + y) * w + x) * 3 + ch;
                    let fi = i + n * (y + h * (x + w * ch));
                    f[fi] = c[ci];
                }
            }
        }
    }
    s.write("f.npy", npy((1, 0), &u8_header("(3, 12, 16, 3)", true), &f));
    label(
        &s.0,
        &["f.npy", "--out", "f-labels.npy", "--probs", "f-probs.npy"],
    )
    .succeeded();
    let read = |name: &str| std::fs::read(s.path(name)).unwrap();
    assert_eq!(
        read("c-probs.npy"),
        read("f-probs.npy"),
        "Fortran order honoured"
    );
    // Versions 2.0 and 3.0 read the same; others are refused by version.
    for v in [(2, 0), (3, 0)] {
        s.write("v.npy", npy(v, &u8_header("(3, 12, 16, 3)", false), &c));
        label(
            &s.0,
            &[
                "v.npy",
                "--out",
                "v-probs.npy.labels",
                "--probs",
                "v-probs.npy",
            ],
        )
        .succeeded();
        assert_eq!(read("c-probs.npy"), read("v-probs.npy"));
    }
    for v in [(1, 1), (4, 0)] {
        s.write("v.npy", npy(v, &u8_header("(3, 12, 16, 3)", false), &c));
        label(&s.0, &["v.npy", "--out", "l.npy"]).refused(&["v.npy", "version"]);
    }
    // Other dtypes are named, not read as bytes.
    for (descr, item) in [
        ("<f4", 4),
        ("|i1", 1),
        ("|b1", 1),
        ("<u2", 2),
        ("|S3", 3),
        ("O", 8),
    ] {
        let dict =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': (3, 12, 16, 3), }}");
        s.write("t.npy", npy((1, 0), &dict, &vec![0; c.len() * item]));
        label(&s.0, &["t.npy", "--out", "l.npy"]).refused(&["t.npy", descr]);
    }
    // Trailing bytes after the data the shape promises.
    let mut longer = c.clone();
    longer.extend([0; 10]);
    s.write(
        "long.npy",
        npy((1, 0), &u8_header("(3, 12, 16, 3)", false), &longer),
    );
    label(&s.0, &["long.npy", "--out", "l.npy"]).refused(&["long.npy", "trailing"]);
    assert!(!s.path("l.npy").exists());
}

#[test]
fn p3_dataset_shards_must_match_the_manifest() {
    let s = Scratch::new("data-shapes");
    let frames = video_bytes(3, 12, 16);
    s.write("ds/manifest.json", manifest(|_| {}));
    // One step too few.
    s.write(
        "ds/shard-00000-frames.npy",
        npy(
            (1, 0),
            &u8_header("(1, 2, 12, 16, 3)", false),
            &frames[..2 * 12 * 16 * 3],
        ),
    );
    label(&s.0, &["ds", "--out", "l.npy"]).refused(&[
        "shard-00000-frames.npy",
        "[1, 2, 12, 16, 3]",
        "[1, 3, 12, 16, 3]",
    ]);
    // Right shape, truncated data.
    let mut cut = npy((1, 0), &u8_header("(1, 3, 12, 16, 3)", false), &frames);
    cut.truncate(cut.len() - 100);
    s.write("ds/shard-00000-frames.npy", cut);
    label(&s.0, &["ds", "--out", "l.npy"]).refused(&["shard-00000-frames.npy", "truncated"]);
    s.write(
        "ds/shard-00000-frames.npy",
        npy((1, 0), &u8_header("(1, 3, 12, 16, 3)", false), &frames),
    );
    label(&s.0, &["ds", "--out", "l.npy"]).succeeded();
}

// 5. Nothing destroyed that we did not create.

#[test]
fn p5_an_output_that_is_an_input_is_refused() {
    let s = Scratch::new("data-clobber");
    s.write("v.npy", small_video());
    std::os::unix::fs::symlink("v.npy", s.path("link.npy")).unwrap();
    std::fs::hard_link(s.path("v.npy"), s.path("hard.npy")).unwrap();
    std::fs::create_dir_all(s.path("sub")).unwrap();
    let before = s.snapshot();
    for out in ["v.npy", "./v.npy", "sub/../v.npy", "link.npy", "hard.npy"] {
        label(&s.0, &["v.npy", "--out", out]).refused(&[out, "input"]);
        label(&s.0, &["v.npy", "--out", "l.npy", "--probs", out]).refused(&[out, "input"]);
    }
    label(&s.0, &["v.npy", "--out", "a.npy", "--probs", "a.npy"]).refused(&["a.npy", "same file"]);
    label(
        &s.0,
        &["v.npy", "--out", "a.npy", "--probs", "./sub/../a.npy"],
    )
    .refused(&["a.npy", "same file"]);
    assert_eq!(s.snapshot(), before, "nothing changed");

    // An image folder: an output named as one of its images.
    std::fs::create_dir_all(s.path("imgs")).unwrap();
    image::RgbImage::from_pixel(16, 12, image::Rgb([10, 20, 30]))
        .save(s.path("imgs/a.png"))
        .unwrap();
    image::RgbImage::new(16, 12)
        .save(s.path("imgs/b.png"))
        .unwrap();
    let before = s.snapshot();
    label(&s.0, &["imgs", "--out", "imgs/b.png"]).refused(&["b.png", "input"]);
    assert_eq!(s.snapshot(), before);

    // A dataset folder: its manifest, its arrays and its sidecars are its own.
    small_dataset(&s.0, "d", &[]).succeeded();
    let before = s.snapshot();
    for out in [
        "d/manifest.json",
        "d/shard-00000-frames.npy",
        "d/shard-00001-actions.npy",
        "d/shard-00000.json",
    ] {
        label(&s.0, &["d", "--out", out]).refused(&[out, "input"]);
    }
    assert_eq!(s.snapshot(), before);
    // Re-running into its own earlier output stays possible.
    label(&s.0, &["v.npy", "--out", "l.npy", "--probs", "p.npy"]).succeeded();
    label(&s.0, &["v.npy", "--out", "l.npy", "--probs", "p.npy"]).succeeded();
    label(&s.0, &["d", "--out", "d-labels.npy"]).succeeded();
}

// 6. No half-written or stale output.

#[test]
fn p6_a_failed_label_run_leaves_no_output_and_no_temporaries() {
    let s = Scratch::new("data-half");
    s.write("v.npy", small_video());
    std::fs::create_dir_all(s.path("outdir")).unwrap();
    let before = s.snapshot();
    label(&s.0, &["v.npy", "--out", "outdir"]).refused(&["outdir", "folder"]);
    label(&s.0, &["v.npy", "--out", "no/such/l.npy"]).refused(&["no/such/l.npy"]);
    // The probabilities cannot be written (after the labels could be): neither appears.
    label(
        &s.0,
        &["v.npy", "--out", "l.npy", "--probs", "/proc/vmsr-probs.npy"],
    )
    .refused(&["vmsr-probs.npy"]);
    assert_eq!(s.snapshot(), before, "no labels, no temporaries");
    // A killed run's temporary is removed by the next run.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    s.write(&format!(".l.npy.{dead}.tmp"), b"half");
    // Old labels and probabilities stay a pair when a re-run fails.
    label(&s.0, &["v.npy", "--out", "l.npy", "--probs", "p.npy"]).succeeded();
    let pair = s.snapshot();
    label(
        &s.0,
        &["v.npy", "--out", "l.npy", "--probs", "/proc/vmsr-probs.npy"],
    )
    .refused(&["vmsr-probs.npy"]);
    assert_eq!(s.snapshot(), pair);
    assert!(
        hidden_leftovers(&s).is_empty(),
        "{:?}",
        hidden_leftovers(&s)
    );
}

#[test]
fn p6_truncated_shards_are_never_complete_and_a_rerun_remakes_them() {
    let s = Scratch::new("data-truncated");
    small_dataset(&s.0, "d", &[]).succeeded();
    let whole = std::fs::read(s.path("d/shard-00001-frames.npy")).unwrap();
    std::fs::remove_file(s.path("d/manifest.json")).unwrap();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(s.path("d/shard-00001-frames.npy"))
        .unwrap();
    f.set_len(whole.len() as u64 - 500).unwrap();
    drop(f);
    vmsr(&s.0, &["dataset", "index", "d"]).refused(&["shard-00001-frames.npy", "truncated"]);
    assert!(
        !s.path("d/manifest.json").exists(),
        "no manifest for a damaged dataset"
    );
    // A header edited to promise a different shape is refused by the recorded shape.
    let mut edited = whole.clone();
    let at = edited.windows(3).position(|w| w == b"(1,").unwrap();
    edited[at + 1] = b'2';
    std::fs::write(s.path("d/shard-00001-frames.npy"), &edited).unwrap();
    vmsr(&s.0, &["dataset", "index", "d"]).refused(&["shard-00001-frames.npy"]);
    // The same command resumes: the damaged shard is remade, the good one kept.
    let r = small_dataset(&s.0, "d", &[]);
    r.succeeded();
    assert!(
        r.stdout.contains("1 shards written, 1 already done"),
        "{}",
        r.stdout
    );
    assert_eq!(
        std::fs::read(s.path("d/shard-00001-frames.npy")).unwrap(),
        whole
    );
    assert!(s.path("d/manifest.json").is_file());
}

#[test]
fn p6_stale_partials_of_a_killed_run_are_removed_on_the_next_run() {
    let s = Scratch::new("data-partial");
    // A pid that has just exited: the writer is gone.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    std::fs::create_dir_all(s.path("d")).unwrap();
    for name in [
        format!(".shard-00000-frames.npy.{dead}.partial"),
        format!(".shard-00007-poses.npy.{dead}.partial"),
        format!(".manifest.json.{dead}.partial"),
        format!(".write-test.{dead}.partial"),
    ] {
        s.write(&format!("d/{name}"), vec![0u8; 4096]);
    }
    // A live process's temporary (this test's) is left alone.
    let live = format!("d/.shard-00001-frames.npy.{}.partial", std::process::id());
    s.write(&live, b"x");
    small_dataset(&s.0, "d", &[]).succeeded();
    let left: Vec<_> = hidden_leftovers(&s);
    assert_eq!(
        left,
        vec![s.path(&live)],
        "only the live writer's file is left"
    );
    // `dataset index` cleans a folder it finds complete.
    std::fs::remove_file(s.path(&live)).unwrap();
    s.write(&format!("d/.shard-00001-frames.npy.{dead}.partial"), b"x");
    vmsr(&s.0, &["dataset", "index", "d"]).succeeded();
    assert!(
        hidden_leftovers(&s).is_empty(),
        "{:?}",
        hidden_leftovers(&s)
    );
}

#[test]
fn p6_a_folder_holding_a_different_dataset_is_refused_before_writing() {
    let s = Scratch::new("data-other");
    small_dataset(&s.0, "d", &["--shard", "0/2", "--seed", "1"]).succeeded();
    let before = s.snapshot();
    small_dataset(&s.0, "d", &["--shard", "1/2", "--seed", "2"])
        .refused(&["shard-00000.json", "seed: found 1, this run wants 2"]);
    assert_eq!(
        s.snapshot(),
        before,
        "nothing written into the other dataset"
    );
    // With --force the other dataset's shards are replaced, and the dataset completes.
    small_dataset(&s.0, "d", &["--shard", "1/2", "--seed", "2", "--force"]).succeeded();
    small_dataset(&s.0, "d", &["--shard", "0/2", "--seed", "2"]).succeeded();
    assert!(s.path("d/manifest.json").is_file());
}

// 11. Errors that say what happened.

#[test]
fn p11_index_names_what_is_wrong_with_the_folder() {
    let s = Scratch::new("data-index");
    vmsr(&s.0, &["dataset", "index", "/nonexistent-vmsr"])
        .refused(&["/nonexistent-vmsr", "no such folder"])
        .says_each_cause_once();
    std::fs::create_dir_all(s.path("empty")).unwrap();
    vmsr(&s.0, &["dataset", "index", "empty"])
        .refused(&["empty", "no finished dataset shards"])
        .says_each_cause_once();
    s.write("file", b"x");
    vmsr(&s.0, &["dataset", "index", "file"]).refused(&["file", "not a folder"]);
    label(&s.0, &["missing.npy", "--out", "l.npy"])
        .refused(&["missing.npy", "No such file"])
        .says_each_cause_once();
    std::fs::create_dir_all(s.path("ds")).unwrap();
    label(&s.0, &["ds/x.npy", "--out", "l.npy"])
        .refused(&["x.npy"])
        .says_each_cause_once();
    s.write("ds/manifest.json", "{");
    label(&s.0, &["ds", "--out", "l.npy"])
        .refused(&["manifest.json"])
        .says_each_cause_once();
}

// 12. Nonsense refused, not ignored.

#[test]
fn p12_shard_names_that_leave_the_folder_are_refused() {
    let s = Scratch::new("data-names");
    s.write(
        "outside-frames.npy",
        npy(
            (1, 0),
            &u8_header("(1, 3, 12, 16, 3)", false),
            &video_bytes(3, 12, 16),
        ),
    );
    std::fs::create_dir_all(s.path("ds")).unwrap();
    let abs = s.path("outside").to_string_lossy().into_owned();
    for name in [
        "../outside",
        abs.as_str(),
        "sub/shard",
        "sub\\shard",
        ".hidden",
        "",
        "a\u{0}b",
    ] {
        let n = name.to_string();
        s.write(
            "ds/manifest.json",
            manifest(move |m| m["shards"][0]["name"] = n.into()),
        );
        label(&s.0, &["ds", "--out", "l.npy"]).refused(&["shards[0].name"]);
    }
    // A name listed twice.
    s.write(
        "ds/manifest.json",
        manifest(|m| {
            m["shards"] = serde_json::json!([
                {"name": "a", "episodes": 1, "seed": 0},
                {"name": "a", "episodes": 1, "seed": 0}
            ]);
            m["episodes"] = 2.into();
        }),
    );
    label(&s.0, &["ds", "--out", "l.npy"]).refused(&["shards[1].name", "twice"]);
    assert!(!s.path("l.npy").exists());
}

#[test]
fn p1_a_hostile_sidecar_sizes_nothing_and_is_named() {
    let s = Scratch::new("data-sidecar");
    small_dataset(&s.0, "d", &[]).succeeded();
    std::fs::remove_file(s.path("d/manifest.json")).unwrap();
    let text = std::fs::read_to_string(s.path("d/shard-00000.json")).unwrap();
    let mut sidecar: serde_json::Value = serde_json::from_str(&text).unwrap();
    sidecar["spec"]["episodes"] = serde_json::json!(u64::MAX);
    s.write("d/shard-00000.json", sidecar.to_string());
    let r = vmsr(&s.0, &["dataset", "index", "d"]);
    r.refused(&["shard-00000.json", "episodes"]);
    assert!(r.elapsed.as_secs() < 20, "took {:?}", r.elapsed);
    // A sidecar naming files outside its shard is not a shard of this dataset.
    sidecar["spec"]["episodes"] = 2.into();
    sidecar["files"][0][0] = "../../etc/passwd".into();
    s.write("d/shard-00000.json", sidecar.to_string());
    vmsr(&s.0, &["dataset", "index", "d"]).refused(&["shard-00000.json", "files"]);
    // A sidecar that is a FIFO is refused, not waited on.
    std::fs::remove_file(s.path("d/shard-00000.json")).unwrap();
    let c = std::ffi::CString::new(s.path("d/shard-00000.json").to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    vmsr(&s.0, &["dataset", "index", "d"]).refused(&["shard-00000.json", "FIFO"]);
    assert!(!s.path("d/manifest.json").exists());
}

#[test]
fn p6_a_killed_run_leaves_no_partials_after_it_is_resumed() {
    let s = Scratch::new("data-killed");
    let args = [
        "dataset",
        "interact",
        "--out",
        "d",
        "--starts",
        "200",
        "--steps",
        "30",
        "--per-shard",
        "100",
        "--jobs",
        "1",
        "--quiet",
    ];
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .args(args)
        .current_dir(&s.0)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while hidden_leftovers(&s).is_empty() && started.elapsed().as_secs() < 30 {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        !hidden_leftovers(&s).is_empty() || s.path("d/manifest.json").is_file(),
        "killed mid-shard"
    );
    vmsr(&s.0, &args).succeeded();
    assert!(
        hidden_leftovers(&s).is_empty(),
        "{:?}",
        hidden_leftovers(&s)
    );
    assert!(s.path("d/manifest.json").is_file());
}

#[test]
fn p11_a_sidecar_that_differs_is_described_in_words() {
    let s = Scratch::new("data-sidecar-words");
    small_dataset(&s.0, "d", &[]).succeeded();
    std::fs::remove_file(s.path("d/manifest.json")).unwrap();
    let text = std::fs::read_to_string(s.path("d/shard-00000.json")).unwrap();
    let good: serde_json::Value = serde_json::from_str(&text).unwrap();
    // Another shard's name in the entry: name, episodes and seed, no Rust struct.
    let mut sidecar = good.clone();
    sidecar["shard"]["name"] = "shard-00001".into();
    s.write("d/shard-00000.json", sidecar.to_string());
    let o = vmsr(&s.0, &["dataset", "index", "d"]);
    o.refused(&[
        "shard-00000.json",
        "`shard-00001`",
        "`shard-00000`",
        "episode",
        "seed",
    ]);
    assert!(!o.stderr.contains("ShardEntry"), "{}", o.stderr);
    assert!(!o.stderr.contains("name:"), "{}", o.stderr);
    // A file list that names a file outside the shard: the file and its shape, in words.
    let mut sidecar = good.clone();
    sidecar["files"][0][0] = "../../etc/passwd".into();
    s.write("d/shard-00000.json", sidecar.to_string());
    let o = vmsr(&s.0, &["dataset", "index", "d"]);
    o.refused(&[
        "shard-00000.json",
        "files",
        "file `../../etc/passwd` shape ",
    ]);
    assert!(!o.stderr.contains("[(\""), "{}", o.stderr);
    assert!(!o.stderr.contains(", ["), "{}", o.stderr);
    let shape = good["files"][0][1]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join("x");
    assert!(
        o.stderr.contains(&format!("shape {shape}")),
        "{shape}: {}",
        o.stderr
    );
    // One file too many.
    let mut sidecar = good;
    let extra = sidecar["files"][0].clone();
    sidecar["files"].as_array_mut().unwrap().push(extra);
    s.write("d/shard-00000.json", sidecar.to_string());
    vmsr(&s.0, &["dataset", "index", "d"]).refused(&[
        "shard-00000.json",
        "files",
        "not part of a shard",
    ]);
}
