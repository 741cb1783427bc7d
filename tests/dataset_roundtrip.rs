//! Datasets round trip through `.npy` (read back with npyz), follow the manifest contract,
//! give the same bytes however the shards are spread over processes and threads, and refuse
//! bad input without leaving anything that looks complete.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use vmsr_sim::dataset::{
    generate, generate_with, index, read_manifest, DatasetError, DatasetKind, DatasetSpec,
    RunOptions, RunReport, ShardSelection, SplitBuildings,
};

/// Buildings are generated once per split and shared by the tests (generation is the slow
/// part of a small dataset in a debug build).
fn make(dir: &Path, spec: &DatasetSpec, options: &RunOptions) -> Result<RunReport, DatasetError> {
    static INTERACT: OnceLock<SplitBuildings> = OnceLock::new();
    static WALKS: OnceLock<SplitBuildings> = OnceLock::new();
    let buildings = match spec.kind {
        DatasetKind::Interact => &INTERACT,
        DatasetKind::Walks | DatasetKind::Videos => &WALKS,
    }
    .get_or_init(|| SplitBuildings::new(&spec.split).unwrap());
    generate_with(dir, spec, options, buildings)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn spec(kind: DatasetKind, episodes: usize, steps: usize) -> DatasetSpec {
    DatasetSpec {
        kind,
        split: match kind {
            DatasetKind::Interact => "train-inverse".into(),
            DatasetKind::Walks | DatasetKind::Videos => "train-video".into(),
        },
        seed: 11,
        episodes,
        steps,
        width: 16,
        height: 12,
        hfov_deg: 60.0,
        per_shard: 2,
        approach_rate: 0.0,
        recovery_rate: 0.0,
        randomise: false,
    }
}

fn options(shards: ShardSelection, jobs: usize) -> RunOptions {
    RunOptions {
        shards,
        jobs,
        force: false,
        progress: false,
    }
}

fn read_u8(path: &Path) -> (Vec<u64>, Vec<u8>) {
    let f =
        npyz::NpyFile::new(std::io::BufReader::new(std::fs::File::open(path).unwrap())).unwrap();
    let shape = f.shape().to_vec();
    (shape, f.into_vec::<u8>().unwrap())
}

fn read_f32(path: &Path) -> (Vec<u64>, Vec<f32>) {
    let f =
        npyz::NpyFile::new(std::io::BufReader::new(std::fs::File::open(path).unwrap())).unwrap();
    let shape = f.shape().to_vec();
    (shape, f.into_vec::<f32>().unwrap())
}

/// Every file of a dataset folder, name → bytes (temporary files would show up here too).
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    files.sort();
    files
}

#[test]
fn interact_round_trip_follows_the_contract() {
    let dir = temp_dir("interact");
    let s = spec(DatasetKind::Interact, 5, 6);
    let report = make(&dir, &s, &options(ShardSelection::ALL, 1)).unwrap();
    assert!(report.manifest_written);
    assert_eq!((report.shards_written, report.episodes_written), (3, 5));

    let m = read_manifest(&dir).unwrap();
    assert_eq!((m.format.as_str(), m.version), ("vmsr-dataset", 1));
    assert_eq!(m.kind, DatasetKind::Interact);
    assert_eq!(
        (m.image.height, m.image.width, m.steps, m.episodes),
        (12, 16, 6, 5)
    );
    assert_eq!(m.buildings.len(), 4);
    let counts: Vec<_> = m.shards.iter().map(|s| s.episodes).collect();
    assert_eq!(counts, vec![2, 2, 1]);
    assert!(m.software.starts_with("vmsr "));
    assert!(dir.join("preview.png").is_file());

    let mut moved_and_changed = 0;
    for shard in &m.shards {
        let n = shard.episodes as u64;
        let f = |suffix: &str| dir.join(format!("{}-{suffix}.npy", shard.name));
        let (shape, frames) = read_u8(&f("frames"));
        assert_eq!(shape, vec![n, 7, 12, 16, 3]);
        let (shape, poses) = read_f32(&f("poses"));
        assert_eq!(shape, vec![n, 7, 3]);
        let (shape, camera) = read_f32(&f("camera"));
        assert_eq!(shape, vec![n, 2]);
        let (shape, actions) = read_u8(&f("actions"));
        assert_eq!(shape, vec![n, 6]);
        let (shape, collided) = read_u8(&f("collided"));
        assert_eq!(shape, vec![n, 6]);
        for c in camera.chunks(2) {
            assert!(
                (0.9..=1.5).contains(&c[0]) && (-25.0..=5.0).contains(&c[1]),
                "{c:?}"
            );
        }
        let frame_len = 12 * 16 * 3;
        for e in 0..n as usize {
            for t in 0..6 {
                let (a, hit) = (actions[e * 6 + t], collided[e * 6 + t]);
                assert!((1..=3).contains(&a), "action {a}");
                assert!(
                    hit == 0 || (hit == 1 && a == 3),
                    "collided {hit} on action {a}"
                );
                let p0 = &poses[(e * 7 + t) * 3..(e * 7 + t) * 3 + 3];
                let p1 = &poses[(e * 7 + t + 1) * 3..(e * 7 + t + 1) * 3 + 3];
                let moved = (p0[0] - p1[0]).hypot(p0[1] - p1[1]);
                match (a, hit) {
                    (3, 0) => assert!([0.2, 0.5, 0.8].iter().any(|s| (moved - s).abs() < 1e-3)),
                    _ => assert!(moved < 1e-6, "{a} {hit} moved {moved}"),
                }
                let f0 = &frames[(e * 7 + t) * frame_len..(e * 7 + t + 1) * frame_len];
                let f1 = &frames[(e * 7 + t + 1) * frame_len..(e * 7 + t + 2) * frame_len];
                if hit == 0 && f0 != f1 {
                    moved_and_changed += 1;
                }
            }
        }
    }
    // Nearly every step that was not blocked changes the view.
    assert!(moved_and_changed >= 20, "{moved_and_changed}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sharded_and_threaded_runs_give_the_same_bytes() {
    let s = spec(DatasetKind::Interact, 5, 3);
    let one = temp_dir("one");
    make(&one, &s, &options(ShardSelection::ALL, 1)).unwrap();
    let split = temp_dir("split");
    let first = make(&split, &s, &options("0/2".parse().unwrap(), 2)).unwrap();
    assert!(!first.manifest_written, "shard 1 is not done yet");
    assert!(!split.join("manifest.json").exists());
    let second = make(&split, &s, &options("1/2".parse().unwrap(), 1)).unwrap();
    assert!(second.manifest_written);
    assert_eq!(contents(&one), contents(&split));
    // A different seed gives different frames.
    let other = temp_dir("other");
    let s2 = DatasetSpec {
        seed: 12,
        ..s.clone()
    };
    make(&other, &s2, &options(ShardSelection::ALL, 1)).unwrap();
    let frames = |d: &Path| std::fs::read(d.join("shard-00000-frames.npy")).unwrap();
    assert_ne!(frames(&one), frames(&other));
    for d in [one, split, other] {
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn walks_round_trip_keeps_the_expert_moves_apart() {
    let dir = temp_dir("walks");
    let s = DatasetSpec {
        per_shard: 3,
        approach_rate: 0.0,
        recovery_rate: 0.0,
        ..spec(DatasetKind::Walks, 3, 8)
    };
    make(&dir, &s, &options(ShardSelection::ALL, 1)).unwrap();
    let m = read_manifest(&dir).unwrap();
    assert_eq!(
        (m.kind, m.episodes, m.shards.len()),
        (DatasetKind::Walks, 3, 1)
    );
    let f = |suffix: &str| dir.join(format!("shard-00000-{suffix}.npy"));
    assert!(!f("actions").exists(), "walks carry no action labels");
    let (shape, _) = read_u8(&f("frames"));
    assert_eq!(shape, vec![3, 9, 12, 16, 3]);
    let (shape, expert) = read_u8(&f("expert"));
    assert_eq!(shape, vec![3, 8]);
    let (shape, moves) = read_f32(&f("moves"));
    assert_eq!(shape, vec![3, 8, 2]);
    let (_, poses) = read_f32(&f("poses"));
    let (_, camera) = read_f32(&f("camera"));
    for c in camera.chunks(2) {
        assert!(
            (0.8..=1.6).contains(&c[0]) && (-35.0..=-5.0).contains(&c[1]),
            "{c:?}"
        );
    }
    for e in 0..3 {
        for t in 0..8 {
            let k = e * 8 + t;
            let (forward, turn) = (moves[2 * k], moves[2 * k + 1]);
            match expert[k] {
                3 => assert!(forward > 0.0 && turn == 0.0),
                1 => assert!(forward == 0.0 && turn > 0.0),
                2 => assert!(forward == 0.0 && turn < 0.0),
                other => panic!("expert move {other}"),
            }
            let p0 = &poses[(e * 9 + t) * 3..(e * 9 + t) * 3 + 3];
            let p1 = &poses[(e * 9 + t + 1) * 3..(e * 9 + t + 1) * 3 + 3];
            assert!(((p1[0] - p0[0]).hypot(p1[1] - p0[1]) - forward).abs() < 1e-3);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_refused_and_nothing_half_written_looks_complete() {
    let dir = temp_dir("bad");
    // Unknown split: named, nothing written.
    let mut s = spec(DatasetKind::Interact, 2, 2);
    s.split = "train-nope".into();
    let e = generate(&dir, &s, &options(ShardSelection::ALL, 1))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("train-nope") && e.contains("train-inverse"),
        "{e}"
    );
    assert!(!dir.join("manifest.json").exists());

    // An output "folder" that is a file.
    let file = temp_dir("a-file");
    std::fs::write(&file, b"x").unwrap();
    let e = make(
        &file.join("sub"),
        &spec(DatasetKind::Interact, 2, 2),
        &options(ShardSelection::ALL, 1),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("a-file"), "{e}");
    let _ = std::fs::remove_file(&file);

    // A complete dataset is not overwritten without force; a different one in the same
    // folder is refused by the setting that differs.
    let s = spec(DatasetKind::Interact, 2, 2);
    make(&dir, &s, &options(ShardSelection::ALL, 1)).unwrap();
    let e = make(&dir, &s, &options(ShardSelection::ALL, 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("--force"), "{e}");
    std::fs::remove_file(dir.join("manifest.json")).unwrap();
    let s3 = DatasetSpec {
        steps: 3,
        ..s.clone()
    };
    let e = make(&dir, &s3, &options(ShardSelection::ALL, 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("steps"), "{e}");
    // The same spec resumes: the shard is done, so nothing is rewritten.
    let resumed = make(&dir, &s, &options(ShardSelection::ALL, 1)).unwrap();
    assert_eq!((resumed.shards_written, resumed.shards_skipped), (0, 1));
    assert!(resumed.manifest_written);
    let forced = make(
        &dir,
        &s3,
        &RunOptions {
            force: true,
            ..options(ShardSelection::ALL, 1)
        },
    )
    .unwrap();
    assert_eq!(forced.shards_written, 1);
    assert_eq!(read_manifest(&dir).unwrap().steps, 3);

    // A shard whose sidecar is missing (a crash before it was written) is not done: index
    // names it and writes no manifest.
    std::fs::remove_file(dir.join("manifest.json")).unwrap();
    std::fs::remove_file(dir.join("shard-00000.json")).unwrap();
    let e = index(&dir).unwrap_err().to_string();
    assert!(e.contains("shard-00000"), "{e}");
    assert!(!dir.join("manifest.json").exists());
    // No temporary files are left behind by any of this.
    assert!(contents(&dir)
        .iter()
        .all(|(name, _)| !name.ends_with(".partial")));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn approaching_walkers_are_seeded_recorded_and_refused_for_interaction() {
    let approach = DatasetSpec {
        approach_rate: 0.2,
        recovery_rate: 0.0,
        ..spec(DatasetKind::Walks, 4, 30)
    };
    let (a, b, plain) = (
        temp_dir("approach-a"),
        temp_dir("approach-b"),
        temp_dir("approach-plain"),
    );
    let one = ShardSelection { index: 0, count: 1 };
    let all = options(one, 1);
    make(&a, &approach, &all).unwrap();
    make(&b, &approach, &options(one, 2)).unwrap();
    make(&plain, &spec(DatasetKind::Walks, 4, 30), &all).unwrap();
    assert_eq!(contents(&a), contents(&b), "same seed, same bytes");
    let moves = |dir: &Path| read_f32(&dir.join("shard-00000-moves.npy")).1;
    assert_ne!(moves(&a), moves(&plain), "approaches change the walks");
    assert_eq!(read_manifest(&a).unwrap().settings["approach_rate"], 0.2);
    // A dataset without approaches says nothing of them: older manifests read the same.
    let text = std::fs::read_to_string(plain.join("manifest.json")).unwrap();
    assert!(!text.contains("approach"), "{text}");
    let bad = DatasetSpec {
        approach_rate: 0.2,
        recovery_rate: 0.0,
        ..spec(DatasetKind::Interact, 2, 5)
    };
    let err = make(&temp_dir("approach-interact"), &bad, &all).unwrap_err();
    assert!(err.to_string().contains("approach-rate"), "{err}");
    // Walks that start facing an obstacle: recorded, seeded, other walks, refused likewise.
    let recovery = DatasetSpec {
        recovery_rate: 0.5,
        ..spec(DatasetKind::Walks, 4, 30)
    };
    let r = temp_dir("recovery");
    make(&r, &recovery, &all).unwrap();
    assert_eq!(read_manifest(&r).unwrap().settings["recovery_rate"], 0.5);
    assert_ne!(moves(&r), moves(&plain), "recoveries change the walks");
    assert!(!text.contains("recovery"), "{text}");
    let bad = DatasetSpec {
        recovery_rate: 0.5,
        ..spec(DatasetKind::Interact, 2, 5)
    };
    let err = make(&temp_dir("recovery-interact"), &bad, &all).unwrap_err();
    assert!(err.to_string().contains("recovery-rate"), "{err}");
    // Domain randomisation: other frames, the same moves and poses (the look draws from its
    // own stream), recorded in the manifest, and the same bytes again for the same seed.
    for kind in [DatasetKind::Interact, DatasetKind::Walks] {
        let plain_spec = spec(kind, 2, 5);
        let random_spec = DatasetSpec {
            randomise: true,
            ..plain_spec.clone()
        };
        let (p, q, q2) = (
            temp_dir(&format!("plain-{kind:?}")),
            temp_dir(&format!("random-{kind:?}")),
            temp_dir(&format!("random2-{kind:?}")),
        );
        make(&p, &plain_spec, &all).unwrap();
        make(&q, &random_spec, &all).unwrap();
        make(&q2, &random_spec, &all).unwrap();
        let file =
            |d: &Path, a: &str| std::fs::read(d.join(format!("shard-00000-{a}.npy"))).unwrap();
        assert_ne!(file(&p, "frames"), file(&q, "frames"), "{kind:?}");
        assert_eq!(file(&q, "frames"), file(&q2, "frames"), "{kind:?}");
        assert_eq!(file(&p, "poses"), file(&q, "poses"), "{kind:?}");
        assert!(read_manifest(&q).unwrap().settings["randomise"]
            .as_str()
            .unwrap()
            .contains("Style::sample"));
        assert!(!std::fs::read_to_string(p.join("manifest.json"))
            .unwrap()
            .contains("randomise"));
        for d in [p, q, q2] {
            std::fs::remove_dir_all(d).unwrap();
        }
    }
    // Videos datasets come from video files (`vmsr label FOLDER`), never from a spec.
    let err = make(
        &temp_dir("videos-spec"),
        &spec(DatasetKind::Videos, 2, 5),
        &all,
    )
    .unwrap_err();
    assert!(err.to_string().contains("vmsr label FOLDER"), "{err}");
    std::fs::remove_dir_all(r).unwrap();
    for d in [a, b, plain] {
        std::fs::remove_dir_all(d).unwrap();
    }
}
