//! `vmsr record interact` over hardware in the loop (`firmware_config/hil.toml`: the real
//! driver on the built-in emulator, the camera rendering the emulated pose): an interaction
//! dataset in the format `vmsr dataset interact` writes, one shard per episode, resumed by the
//! same command, kept whole through a Ctrl-C, and refused where it would mix recordings.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

#[path = "support/hil.rs"]
mod hil;
use hil::{bounded, finish, root, signal, vmsr};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn record(out: &Path, steps: u32, episode: u32) -> std::process::Command {
    let mut cmd = vmsr();
    cmd.args(["record", "interact", "--config"])
        .arg(root().join("firmware_config/hil.toml"))
        .args([
            "--steps",
            &steps.to_string(),
            "--episode-steps",
            &episode.to_string(),
        ])
        .arg("--out")
        .arg(out);
    cmd
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

fn npy(path: &Path) -> (Vec<u64>, npyz::NpyFile<std::fs::File>) {
    let f = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    (f.shape().to_vec(), f)
}

/// Each odometry pose follows its move: a turn turns by about `turn_deg`, a forward move that
/// did not bump goes about `step_m`.
fn moves_follow(poses: &[f32], actions: &[u8], collided: &[u8], step_m: f32, turn_deg: f32) {
    for t in 0..actions.len() {
        let (a, b) = (&poses[3 * t..3 * t + 3], &poses[3 * t + 3..3 * t + 6]);
        let moved = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let turned = (b[2] - a[2]).sin().asin().abs().to_degrees();
        match (actions[t], collided[t]) {
            (1 | 2, _) => assert!(
                (turned - turn_deg).abs() < 3.0,
                "step {t}: {turned}° of {turn_deg}°"
            ),
            (3, 0) => assert!(
                (moved - step_m).abs() < 0.03,
                "step {t}: {moved} m of {step_m} m"
            ),
            _ => {}
        }
    }
}

/// The command exits 1 with `says` in its error.
fn refused(cmd: std::process::Command, says: &str) {
    let o = bounded(cmd, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(says), "{err}");
}

fn hidden_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect()
}

#[test]
fn random_interaction_over_hil_is_an_interaction_dataset_and_resumes() {
    let out = scratch("resume");
    let o = bounded(record(&out, 20, 10), Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = manifest(&out);
    assert_eq!(m["kind"], "interact");
    assert_eq!(m["split"], "recorded");
    assert_eq!(
        (m["episodes"].as_u64(), m["steps"].as_u64()),
        (Some(2), Some(10))
    );
    assert_eq!(m["settings"]["drop_collided"], true);
    assert_eq!(m["settings"]["turn_after_bump"], true);
    assert_eq!(m["settings"]["backend"], "hil");
    for k in 0..2 {
        let file = |s: &str| out.join(format!("shard-0000{k}-{s}.npy"));
        assert_eq!(npy(&file("frames")).0, [1, 11, 60, 80, 3]);
        assert_eq!(npy(&file("camera")).0, [1, 2]);
        let (shape, actions) = npy(&file("actions"));
        assert_eq!(shape, [1, 10]);
        let actions: Vec<u8> = actions.into_vec().unwrap();
        assert!(actions.iter().all(|a| (1..=3).contains(a)), "{actions:?}");
        let collided: Vec<u8> = npy(&file("collided")).1.into_vec().unwrap();
        assert!(collided.iter().all(|c| *c <= 1));
        // After a bump, a turn: the robot still faces what it hit.
        for t in 0..9 {
            if collided[t] == 1 {
                assert!(
                    matches!(actions[t + 1], 1 | 2),
                    "step {t}: {actions:?} {collided:?}"
                );
            }
        }
        // Each pose follows its move (odometry of the real driver): a turn turns by about
        // 30°, a forward move that did not bump goes about 0.4 m.
        let poses: Vec<f32> = npy(&file("poses")).1.into_vec().unwrap();
        moves_follow(&poses, &actions, &collided, 0.4, 30.0);
    }
    let first = std::fs::read(out.join("shard-00000-frames.npy")).unwrap();
    // The same command with more steps goes on: the episodes so far are kept as they are.
    let o = bounded(record(&out, 30, 10), Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("resuming: 2 of 3 episodes"));
    assert_eq!(manifest(&out)["episodes"], 3);
    assert_eq!(
        std::fs::read(out.join("shard-00000-frames.npy")).unwrap(),
        first
    );
    // Within a session the robot goes on from where the last episode ended; a resumed session
    // starts elsewhere (on the emulator: a new free pose, as if carried to another room).
    let poses = |k: usize| -> Vec<f32> {
        npy(&out.join(format!("shard-0000{k}-poses.npy")))
            .1
            .into_vec()
            .unwrap()
    };
    let (p0, p1, p2) = (poses(0), poses(1), poses(2));
    assert_eq!(
        p1[..3],
        p0[p0.len() - 3..],
        "episode 1 starts where 0 ended"
    );
    let apart = ((p2[0] - p0[0]).powi(2) + (p2[1] - p0[1]).powi(2)).sqrt();
    assert!(
        apart > 0.5,
        "the resumed session starts {apart} m from the first"
    );
    // Done already: nothing moves.
    let o = bounded(record(&out, 25, 10), Duration::from_secs(60));
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("already holds 3 episodes"));
    // Another episode length, or a folder with another kind of dataset, is refused.
    refused(
        record(&out, 40, 20),
        "--episode-steps 10, and this one wants 20",
    );
    assert_eq!(manifest(&out)["episodes"], 3);
    assert!(hidden_files(&out).is_empty(), "{:?}", hidden_files(&out));
    let walks = scratch("walks");
    let o = vmsr()
        .args([
            "dataset", "walks", "--clips", "2", "--len", "4", "--quiet", "--out",
        ])
        .arg(&walks)
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = bounded(record(&walks, 10, 10), Duration::from_secs(60));
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a recording of interaction"));
    // A start that fails (no robot on the port) leaves no folder behind.
    let nowhere = scratch("nowhere");
    let mut cmd = vmsr();
    cmd.args(["record", "interact", "--steps", "5", "--config"])
        .arg(root().join("firmware_config/create2.toml"))
        .arg("--out")
        .arg(&nowhere);
    let config = std::fs::read_to_string(root().join("firmware_config/create2.toml")).unwrap();
    let port = config
        .lines()
        .find_map(|l| l.trim().strip_prefix("port = \""))
        .and_then(|l| l.split('"').next())
        .unwrap();
    if !Path::new(port).exists() {
        let o = bounded(cmd, Duration::from_secs(60));
        assert_eq!(
            o.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!nowhere.exists());
    }
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&walks);
}

#[test]
fn ctrl_c_keeps_every_finished_episode_whole_and_the_same_command_goes_on() {
    let out = scratch("sigint");
    let child = record(&out, 200, 4)
        .arg("--quiet")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !out.join("manifest.json").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no episode recorded"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Mid-episode: a move or two into the next one.
    std::thread::sleep(Duration::from_millis(700));
    signal(&child, libc::SIGINT);
    let (status, err) = finish(child, Duration::from_secs(30));
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("finished episodes are kept"), "{err}");
    let m = manifest(&out);
    let n = m["episodes"].as_u64().unwrap() as usize;
    assert!((1..50).contains(&n), "{n}");
    assert_eq!(m["shards"].as_array().unwrap().len(), n);
    for k in 0..n {
        assert_eq!(
            npy(&out.join(format!("shard-{k:05}-frames.npy"))).0,
            [1, 5, 60, 80, 3]
        );
    }
    assert!(hidden_files(&out).is_empty(), "{:?}", hidden_files(&out));
    // Going on to n + 1 episodes records exactly one more.
    let steps = 4 * (n as u32 + 1);
    let o = bounded(record(&out, steps, 4), Duration::from_secs(60));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(manifest(&out)["episodes"].as_u64(), Some(n as u64 + 1));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn drawn_moves_give_each_episode_a_step_and_a_turn_of_its_own() {
    let out = scratch("draw");
    let mut draw = record(&out, 24, 6);
    draw.arg("--draw-moves");
    let o = bounded(draw, Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = manifest(&out);
    assert_eq!(m["settings"]["moves"]["turn_deg_choices"][0], 18.0);
    let mut sizes = Vec::new();
    for k in 0..4 {
        let file = |s: &str| out.join(format!("shard-0000{k}-{s}.npy"));
        let (shape, moves) = npy(&file("moves"));
        assert_eq!(shape, [1, 2]);
        let moves: Vec<f32> = moves.into_vec().unwrap();
        let (step, turn) = (moves[0], moves[1]);
        assert!([0.2, 0.4, 0.6, 0.8].contains(&step), "{step}");
        assert!([18.0, 24.0, 30.0, 36.0].contains(&turn), "{turn}");
        sizes.push((step.to_bits(), turn.to_bits()));
        // The driver moved by the episode's sizes (its odometry says so).
        let actions: Vec<u8> = npy(&file("actions")).1.into_vec().unwrap();
        let collided: Vec<u8> = npy(&file("collided")).1.into_vec().unwrap();
        let poses: Vec<f32> = npy(&file("poses")).1.into_vec().unwrap();
        moves_follow(&poses, &actions, &collided, step, turn);
    }
    sizes.sort_unstable();
    sizes.dedup();
    assert!(sizes.len() > 1, "four episodes, one size: {sizes:?}");
    // Resumed without drawing: refused, the recording's moves would mix.
    refused(record(&out, 30, 6), "moves");
    assert_eq!(manifest(&out)["episodes"], 4);
}
