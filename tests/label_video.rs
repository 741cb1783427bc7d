//! `vmsr label VIDEO`: a video file decoded by ffmpeg (a child process), its frames picked by
//! `--fps` or `--every`, cropped about the centre to the trained field of view at the models'
//! aspect, scaled to ψ's size and kept beside the labels; and the clear errors for a missing
//! ffmpeg, a file that is not a video and a video too short for a pair. Needs ffmpeg
//! (`.ci/run` installs it): these tests are not skipped without it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "support/hil.rs"]
mod hil;
use hil::{root, vmsr};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-label-video-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// An H.264 test pattern of `size` at 30 fps for `seconds`.
fn video(dir: &Path, name: &str, size: &str, seconds: &str) -> PathBuf {
    let path = dir.join(name);
    let o = Command::new("ffmpeg")
        .args(["-nostdin", "-v", "error", "-f", "lavfi", "-i"])
        .arg(format!("testsrc2=size={size}:rate=30:duration={seconds}"))
        .args(["-pix_fmt", "yuv420p", "-c:v", "libx264"])
        .arg(&path)
        .output()
        .expect("ffmpeg makes the test video (Debian: apt install ffmpeg)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    path
}

fn label(input: &Path, out: &Path, extra: &[&str]) -> Output {
    vmsr()
        .arg("label")
        .arg(input)
        .arg("--out")
        .arg(out)
        .arg("--models")
        .arg(root().join("models"))
        .args(extra)
        .output()
        .unwrap()
}

fn shape(path: &Path) -> Vec<u64> {
    let npy = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    npy.shape().to_vec()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_video_is_picked_cropped_scaled_labelled_and_its_frames_kept() {
    let dir = scratch("ok");
    // 4:3 at the trained 60 degrees: the whole frame, no warning.
    let v = video(&dir, "walk.mp4", "640x480", "2");
    let out = dir.join("labels.npy");
    let o = label(&v, &out, &["--hfov", "60"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("6 frames picked from 640x480, cropped to 640x480"),
        "{said}"
    );
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    // 2 s at the default 3 a second: 6 frames, 5 pairs; the frames at ψ's 80x60.
    assert_eq!(shape(&out), [5]);
    assert_eq!(shape(&dir.join("labels-frames.npy")), [6, 60, 80, 3]);
    // Every 15th of 60 frames: 4; the frames where --frames says.
    let frames = dir.join("picked.npy");
    let o = label(
        &v,
        &dir.join("l2.npy"),
        &[
            "--every",
            "15",
            "--hfov",
            "60",
            "--frames",
            frames.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(shape(&dir.join("l2.npy")), [3]);
    assert_eq!(shape(&frames), [4, 60, 80, 3]);
    // A 16:9 phone video at 70 degrees is too short for 60 degrees at 4:3: its whole height,
    // fewer degrees across, and a warning that says so.
    let wide = video(&dir, "phone.mov", "640x360", "1");
    let o = label(&wide, &dir.join("l3.npy"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("cropped to 480x360"));
    assert!(
        stderr(&o).contains("warning: the frames show 55.4°"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn no_ffmpeg_a_non_video_and_a_one_frame_video_are_clear_errors() {
    let dir = scratch("bad");
    let v = video(&dir, "one.mp4", "320x240", "0.02");
    let o = label(&v, &dir.join("a.npy"), &["--every", "1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("frame(s) picked; a pair needs two"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("a.npy").exists() && !dir.join("a-frames.npy").exists());
    std::fs::write(dir.join("notes.mp4"), "not a video").unwrap();
    let o = label(&dir.join("notes.mp4"), &dir.join("b.npy"), &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("notes.mp4: not a video ffprobe reads"),
        "{}",
        stderr(&o)
    );
    // ffmpeg missing from PATH.
    let empty = dir.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let o = vmsr()
        .env("PATH", &empty)
        .arg("label")
        .arg(&v)
        .arg("--out")
        .arg(dir.join("c.npy"))
        .arg("--models")
        .arg(root().join("models"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("ffprobe is not installed"),
        "{}",
        stderr(&o)
    );
    // Video options on what is not a video; the frames on the video itself.
    let o = label(&root().join("models"), &dir.join("d.npy"), &["--fps", "2"]);
    assert_eq!(o.status.code(), Some(1));
    let frames_on_input = ["--frames", v.to_str().unwrap()];
    let o = label(&v, &dir.join("e.npy"), &frames_on_input);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--frames"), "{}", stderr(&o));
    assert!(v.is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vmsr sim video`: an expert walk filmed as an H.264 video by a camera that is not the
/// robot's (1.5 m high, 70° across, 16:9, 640x360), `frames` a move, and its true moves.
fn filmed_walk(dir: &Path, name: &str, seed: u64, moves: usize, frames: u32) -> (PathBuf, PathBuf) {
    let (out, truth) = (dir.join(name), dir.join(format!("{name}-moves.npy")));
    let o = vmsr()
        .args([
            "sim",
            "video",
            "--building",
            "val",
            "--seed",
            &seed.to_string(),
        ])
        .args([
            "--moves",
            &moves.to_string(),
            "--frames-per-move",
            &frames.to_string(),
        ])
        .args([
            "--width",
            "640",
            "--height",
            "360",
            "--hfov",
            "70",
            "--camera-height",
            "1.5",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    (out, truth)
}

fn u8s(path: &Path) -> Vec<u8> {
    let npy = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    npy.into_vec().unwrap()
}

fn agreement(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64
}

#[test]
fn a_filmed_walk_is_labelled_as_its_true_moves_picking_by_count_and_by_rate() {
    let dir = scratch("filmed");
    // 10 frames a move at 30 fps: `--every 10` and `--fps 3` pick one frame per move.
    let (video, truth) = filmed_walk(&dir, "walk.mp4", 0, 60, 10);
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(&video)
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&probe.stdout).trim(),
        "h264,640,360,601"
    );
    let moves = u8s(&truth);
    assert_eq!(moves.len(), 60);
    assert!(moves.iter().all(|&m| (1..=3).contains(&m)), "{moves:?}");
    for pick in [["--every", "10"], ["--fps", "3"]] {
        let out = dir.join(format!("labels-{}.npy", pick[0].trim_start_matches('-')));
        let o = label(&video, &out, &pick);
        assert!(o.status.success(), "{}", stderr(&o));
        let labels = u8s(&out);
        let agree = agreement(&labels, &moves);
        assert!(
            agree >= 0.85,
            "{pick:?}: {agree:.3} of the labels are the true moves"
        );
    }
    // Frames picked mid-move instead (every 5th: two a move) are not one move apart.
    let o = label(&video, &dir.join("half.npy"), &["--every", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(shape(&dir.join("half.npy")), [120]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_folder_of_videos_becomes_a_dataset_of_episodes_with_their_labels() {
    let dir = scratch("folder");
    let videos = dir.join("videos");
    std::fs::create_dir_all(&videos).unwrap();
    let (a, a_truth) = filmed_walk(&videos, "a.mp4", 1, 25, 4);
    let (_b, _) = filmed_walk(&videos, "b.mp4", 2, 12, 4);
    let (_c, _) = filmed_walk(&videos, "c.mp4", 3, 6, 4);
    let out = dir.join("labels.npy");
    let o = label(&videos, &out, &["--every", "4", "--steps", "10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // a: 25 moves -> 2 episodes (5 left over), b: 12 -> 1, c: 6 -> none (a warning).
    assert!(
        stderr(&o).contains("c.mp4: 7 frames picked, fewer than one episode"),
        "{}",
        stderr(&o)
    );
    assert_eq!(shape(&out), [3, 10]);
    let frames = dir.join("labels-frames");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(frames.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["kind"], "videos");
    assert_eq!(manifest["episodes"], 3);
    assert_eq!(
        manifest["buildings"],
        serde_json::json!(["a.mp4", "b.mp4", "c.mp4"])
    );
    assert_eq!(
        shape(&frames.join("shard-00000-frames.npy")),
        [2, 11, 60, 80, 3]
    );
    // The first video's labels are its moves, episode by episode.
    let labels = u8s(&out);
    let truth = u8s(&a_truth);
    assert!(agreement(&labels[..20], &truth[..20]) >= 0.85);
    // Training reads exactly what was labelled: the dataset labels the same.
    let again = dir.join("again.npy");
    let o = label(&frames, &again, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(u8s(&again), labels);
    // A re-run replaces the frames dataset it wrote; labels inside it are refused, as are
    // a folder of images and videos together and --steps for a single video.
    let o = label(&videos, &out, &["--every", "4", "--steps", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(shape(&out), [1, 20]);
    let frames_flag = ["--frames", frames.to_str().unwrap(), "--every", "4"];
    let o = label(&videos, &frames.join("x.npy"), &frames_flag);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("inside the --frames folder"),
        "{}",
        stderr(&o)
    );
    let o = label(
        &videos,
        &dir.join("y.npy"),
        &["--frames", videos.to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(videos.join("a.mp4").is_file() && !dir.join("y.npy").exists());
    std::fs::write(videos.join("photo.png"), b"not looked at").unwrap();
    let o = label(&videos, &dir.join("z.npy"), &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("both images and videos"),
        "{}",
        stderr(&o)
    );
    let o = label(&a, &dir.join("w.npy"), &["--steps", "10"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("--steps is for a folder of videos"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sim_video_refuses_odd_sizes_and_unknown_containers_and_writes_nothing() {
    let dir = scratch("sim-bad");
    let run = |extra: &[&str]| {
        vmsr()
            .args(["sim", "video", "--moves", "3"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = dir.join("v.mp4");
    let o = run(&["--width", "641", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("must be even"), "{}", stderr(&o));
    let avi = dir.join("v.avi");
    let o = run(&["--out", avi.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("expected a video file name ending in"),
        "{}",
        stderr(&o)
    );
    let o = run(&[
        "--out",
        out.to_str().unwrap(),
        "--truth",
        dir.join("t.txt").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("expected a .npy file name"),
        "{}",
        stderr(&o)
    );
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
    assert!(left.is_empty(), "{left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
