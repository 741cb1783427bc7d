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
