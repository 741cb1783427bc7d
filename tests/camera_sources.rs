//! Camera sources against real child processes and real image files: frames arrive byte-exact,
//! the newest frame wins, silence times out, exits and short frames are reported with their
//! cause, folders replay in name order at the configured size, and bad config names its key.

use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use vmsr_runtime::camera::{CameraError, CameraSource, CommandSource, FolderSource, RobotCamera};
use vmsr_runtime::hal::{Camera, Error, ErrorKind};

const W: u32 = 4;
const H: u32 = 3;
const LEN: usize = (W * H * 3) as usize;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-camera-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Frame `n`: every byte differs from the other frames' and the 36 bytes are all distinct.
fn frame_bytes(n: u8) -> Vec<u8> {
    (0..LEN as u8)
        .map(|i| i.wrapping_mul(7).wrapping_add(n * 50))
        .collect()
}

/// Writes frames `1..=count` to `dir/f<n>` and returns their paths.
fn frame_files(dir: &Path, count: u8) -> Vec<String> {
    (1..=count)
        .map(|n| {
            let path = dir.join(format!("f{n}"));
            std::fs::write(&path, frame_bytes(n)).unwrap();
            path.display().to_string()
        })
        .collect()
}

fn sh(script: &str, deadline_ms: u64) -> CommandSource {
    let args = vec!["-c".to_string(), script.to_string()];
    CommandSource::spawn("sh", &args, W, H, Duration::from_millis(deadline_ms)).unwrap()
}

/// Waits (bounded) until the reader thread has taken `n` frames off the pipe.
fn wait_for_frames(cam: &CommandSource, n: u64) {
    let start = Instant::now();
    while cam.frames_received() < n {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "only {} frames",
            cam.frames_received()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn child_frames_arrive_byte_exact_and_in_order() {
    let dir = temp_dir("exact");
    let f = frame_files(&dir, 2);
    let mut cam = sh(
        &format!("cat {}; sleep 0.3; cat {}; sleep 0.3", f[0], f[1]),
        2000,
    );
    let mut frame = RgbImage::new(1, 1);
    cam.capture(&mut frame).unwrap();
    assert_eq!(
        frame.dimensions(),
        (W, H),
        "capture sets the configured size"
    );
    assert_eq!(frame.as_raw(), &frame_bytes(1));
    cam.capture(&mut frame).unwrap();
    assert_eq!(frame.as_raw(), &frame_bytes(2));
}

#[test]
fn newest_frame_wins_when_several_are_buffered() {
    let dir = temp_dir("newest");
    let f = frame_files(&dir, 5);
    let mut cam = sh(&format!("cat {}; exec sleep 5", f.join(" ")), 100);
    wait_for_frames(&cam, 5);
    let mut frame = RgbImage::new(W, H);
    cam.capture(&mut frame).unwrap();
    assert_eq!(
        frame.as_raw(),
        &frame_bytes(5),
        "the newest frame, not the first"
    );
    // The four older frames are gone, not queued behind it.
    let e = cam.capture(&mut frame).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
}

#[test]
fn silent_child_times_out_within_the_deadline() {
    let deadline = Duration::from_millis(100);
    let mut cam = CommandSource::spawn("sleep", &["10".to_string()], W, H, deadline).unwrap();
    let mut frame = RgbImage::new(W, H);
    let start = Instant::now();
    let e = cam.capture(&mut frame).unwrap_err();
    let elapsed = start.elapsed();
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(elapsed >= deadline, "gave up early: {elapsed:?}");
    assert!(
        elapsed < deadline * 5,
        "waited {elapsed:?} for a {deadline:?} deadline"
    );
    assert!(e.to_string().contains("100 ms"), "{e}");
}

#[test]
fn exited_child_is_disconnected_with_status_and_stderr() {
    let mut cam = sh("echo 'no camera at /dev/video9' >&2; exit 3", 2000);
    let mut frame = RgbImage::new(W, H);
    let start = Instant::now();
    let e = cam.capture(&mut frame).unwrap_err();
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    let msg = e.to_string();
    assert!(msg.contains("exit status: 3"), "{msg}");
    assert!(msg.contains("no camera at /dev/video9"), "{msg}");
}

#[test]
fn frames_before_the_exit_are_still_delivered() {
    let dir = temp_dir("then-exit");
    let f = frame_files(&dir, 1);
    let mut cam = sh(&format!("cat {}", f[0]), 2000);
    let mut frame = RgbImage::new(W, H);
    cam.capture(&mut frame).unwrap();
    assert_eq!(frame.as_raw(), &frame_bytes(1));
    let e = cam.capture(&mut frame).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    assert!(e.to_string().contains("after 1 frames"), "{e}");
}

#[test]
fn partial_last_frame_is_an_error_naming_the_counts() {
    let dir = temp_dir("partial");
    let f = frame_files(&dir, 2);
    let mut cam = sh(&format!("cat {}; head -c 10 {}", f[0], f[1]), 2000);
    let mut frame = RgbImage::new(W, H);
    cam.capture(&mut frame).unwrap();
    assert_eq!(frame.as_raw(), &frame_bytes(1));
    let e = cam.capture(&mut frame).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
    let msg = e.to_string();
    assert!(msg.contains("got 10 of 36 bytes"), "{msg}");
    assert_eq!(
        frame.as_raw(),
        &frame_bytes(1),
        "the partial bytes never reach the frame"
    );
}

#[test]
fn dropping_the_source_kills_and_reaps_the_child() {
    let cam =
        CommandSource::spawn("sleep", &["30".into()], W, H, Duration::from_millis(50)).unwrap();
    let proc_dir = PathBuf::from(format!("/proc/{}", cam.pid()));
    assert!(proc_dir.exists());
    drop(cam);
    // Reaped, not a zombie: the pid's /proc entry is gone.
    assert!(!proc_dir.exists(), "{} still exists", proc_dir.display());
}

#[test]
fn missing_program_is_named() {
    let e = CommandSource::spawn("no-such-camera-tool", &[], W, H, Duration::from_millis(50))
        .err()
        .unwrap();
    assert!(e.to_string().contains("no-such-camera-tool"), "{e}");
}

fn save_png(path: &Path, w: u32, h: u32, pixel: impl Fn(u32, u32) -> Rgb<u8>) {
    RgbImage::from_fn(w, h, pixel).save(path).unwrap();
}

#[test]
fn folder_replays_in_name_order_resized() {
    let dir = temp_dir("folder");
    // Written out of order; byte order of names is 001 < 002 < 010.
    save_png(&dir.join("010.png"), 8, 6, |_, _| Rgb([0, 0, 200]));
    save_png(&dir.join("001.png"), 8, 6, |_, _| Rgb([200, 0, 0]));
    save_png(&dir.join("002.PNG"), 2, 1, |x, _| {
        if x == 0 {
            Rgb([0, 255, 0])
        } else {
            Rgb([255, 255, 255])
        }
    });
    std::fs::write(dir.join("notes.txt"), "not an image").unwrap();
    let mut cam = FolderSource::open(&dir, false, W, H).unwrap();
    assert_eq!(cam.files().len(), 3, "{:?}", cam.files());

    let mut frame = RgbImage::new(1, 1);
    cam.capture(&mut frame).unwrap();
    assert_eq!(frame.dimensions(), (W, H));
    assert!(frame.pixels().all(|p| *p == Rgb([200, 0, 0])));
    cam.capture(&mut frame).unwrap();
    // Upscaled 2x1 -> 4x3: green on the left, white on the right.
    assert_eq!(*frame.get_pixel(0, 1), Rgb([0, 255, 0]));
    assert_eq!(*frame.get_pixel(W - 1, 1), Rgb([255, 255, 255]));
    cam.capture(&mut frame).unwrap();
    assert!(frame.pixels().all(|p| *p == Rgb([0, 0, 200])));

    let e = cam.capture(&mut frame).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    assert!(
        e.to_string().contains("replay finished after 3 frames"),
        "{e}"
    );
}

#[test]
fn folder_loops_when_asked_and_reads_jpeg() {
    let dir = temp_dir("loop");
    let grey = RgbImage::from_pixel(W, H, Rgb([128, 128, 128]));
    grey.save(dir.join("a.jpg")).unwrap();
    save_png(&dir.join("b.png"), W, H, |_, _| Rgb([10, 20, 30]));
    let mut cam = FolderSource::open(&dir, true, W, H).unwrap();
    let mut frame = RgbImage::new(W, H);
    for round in 0..3 {
        cam.capture(&mut frame).unwrap();
        let p = frame.get_pixel(1, 1);
        assert!(
            p.0.iter().all(|&c| c.abs_diff(128) <= 3),
            "round {round}: {p:?}"
        );
        cam.capture(&mut frame).unwrap();
        assert_eq!(*frame.get_pixel(1, 1), Rgb([10, 20, 30]));
    }
    assert_eq!(cam.frames(), 6);
}

#[test]
fn empty_or_missing_folder_is_refused_at_open_naming_it() {
    let dir = temp_dir("empty");
    std::fs::write(dir.join("readme.md"), "no images here").unwrap();
    let e = FolderSource::open(&dir, false, W, H).err().unwrap();
    assert!(matches!(e, CameraError::EmptyFolder { .. }), "{e}");
    assert!(e.to_string().contains(&dir.display().to_string()), "{e}");

    let missing = dir.join("nope");
    let e = FolderSource::open(&missing, false, W, H).err().unwrap();
    assert!(
        e.to_string().contains(&missing.display().to_string()),
        "{e}"
    );
}

#[test]
fn corrupt_image_is_a_protocol_error_naming_the_file() {
    let dir = temp_dir("corrupt");
    save_png(&dir.join("1.png"), W, H, |_, _| Rgb([1, 2, 3]));
    let bad = dir.join("2.png");
    std::fs::write(&bad, b"\x89PNG\r\n\x1a\nthis is not the rest of a png").unwrap();
    let mut cam = FolderSource::open(&dir, false, W, H).unwrap();
    let mut frame = RgbImage::new(W, H);
    cam.capture(&mut frame).unwrap();
    let e = cam.capture(&mut frame).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
    assert!(e.to_string().contains(&bad.display().to_string()), "{e}");
}

/// `[camera.source]` as it sits in a config file.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    camera: CameraTable,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraTable {
    source: CameraSource,
}

fn parse(text: &str) -> Result<CameraSource, String> {
    toml::from_str::<File>(text)
        .map(|f| f.camera.source)
        .map_err(|e| e.to_string())
}

#[test]
fn config_reads_naturally_and_opens() {
    let dir = temp_dir("config");
    let f = frame_files(&dir, 1);
    let text = format!(
        "[camera.source]\nkind = \"command\"\nprogram = \"cat\"\nargs = [\"{}\"]\ndeadline_ms = 500\n",
        f[0]
    );
    let source = parse(&text).unwrap();
    assert_eq!(source.deadline(), Some(Duration::from_millis(500)));
    let mut cam = RobotCamera::open(&source, W, H).unwrap();
    let mut frame = RgbImage::new(W, H);
    cam.capture(&mut frame).unwrap();
    assert_eq!(frame.as_raw(), &frame_bytes(1));

    let folder = parse("[camera.source]\nkind = \"folder\"\npath = \"rec\"\nloop = true\n");
    assert_eq!(
        folder.unwrap(),
        CameraSource::Folder {
            path: "rec".into(),
            looped: true
        }
    );
}

#[test]
fn unknown_key_is_named() {
    let e = parse("[camera.source]\nkind = \"stdin\"\ndeadline = 100\n").unwrap_err();
    assert!(e.contains("deadline"), "{e}");
    let e = parse("[camera.source]\nkind = \"folder\"\npath = \"x\"\nrepeat = true\n").unwrap_err();
    assert!(e.contains("repeat"), "{e}");
}

#[test]
fn zero_deadline_is_refused_naming_the_key() {
    let source =
        parse("[camera.source]\nkind = \"command\"\nprogram = \"cat\"\ndeadline_ms = 0\n").unwrap();
    let e = source.validate().unwrap_err().to_string();
    assert!(e.contains("camera.source.deadline_ms"), "{e}");
    let e = RobotCamera::open(&source, W, H).err().unwrap().to_string();
    assert!(e.contains("camera.source.deadline_ms"), "{e}");
}

#[test]
fn sim_source_is_left_to_the_caller() {
    let source = parse("[camera.source]\nkind = \"sim\"\n").unwrap();
    let e = RobotCamera::open(&source, W, H).err().unwrap();
    assert!(matches!(e, CameraError::SimSource), "{e}");
}

#[cfg(feature = "v4l2")]
#[test]
fn missing_video_device_is_named() {
    let source =
        parse("[camera.source]\nkind = \"v4l2\"\ndevice = \"/dev/no-such-video\"\n").unwrap();
    let e = RobotCamera::open(&source, W, H).err().unwrap();
    assert!(e.to_string().contains("/dev/no-such-video"), "{e}");
}

#[test]
fn dropping_a_command_source_ends_its_whole_process_group() {
    let dir = temp_dir("group");
    let pidfile = dir.join("grandchild.pid");
    let script = format!(
        "sleep 100 & echo $! > {}; exec sleep 100",
        pidfile.display()
    );
    let cam = sh(&script, 50);
    let start = Instant::now();
    while std::fs::read_to_string(&pidfile).map_or(true, |s| !s.ends_with('\n')) {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "the script never ran"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let pid = std::fs::read_to_string(&pidfile)
        .unwrap()
        .trim()
        .to_string();
    // Running, or a zombie waiting for a reaper that is not ours (a container's init).
    let alive = || {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|s| s.rsplit(')').next().map(|r| r.trim().to_string()))
            .is_some_and(|state| !state.starts_with('Z'))
    };
    assert!(alive(), "the grandchild runs while the source does");
    drop(cam);
    let start = Instant::now();
    while alive() && start.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!alive(), "grandchild {pid} outlived its camera source");
}

#[test]
fn a_y4m_child_is_converted_and_a_wrong_size_is_refused_by_the_header() {
    use vmsr_runtime::camera::StreamFormat;
    let dir = temp_dir("y4m");
    // 4x3 4:4:4, full range: Y 255 and neutral chroma is white.
    let mut bytes = b"YUV4MPEG2 W4 H3 F10:1 Ip A1:1 C444 XCOLORRANGE=FULL\n".to_vec();
    bytes.extend_from_slice(b"FRAME\n");
    bytes.extend(std::iter::repeat_n(255u8, 12));
    bytes.extend(std::iter::repeat_n(128u8, 24));
    let file = dir.join("white.y4m");
    std::fs::write(&file, &bytes).unwrap();
    let args = vec![file.display().to_string()];
    let deadline = Duration::from_millis(500);
    let mut cam =
        CommandSource::spawn_with_format("cat", &args, StreamFormat::Y4m, W, H, deadline).unwrap();
    let mut frame = RgbImage::new(W, H);
    cam.capture(&mut frame).unwrap();
    assert!(
        frame.pixels().all(|p| *p == Rgb([255, 255, 255])),
        "{frame:?}"
    );
    let e = cam.capture(&mut frame).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    // The same stream, configured as 8x3: refused at the header, before any frame.
    let mut cam =
        CommandSource::spawn_with_format("cat", &args, StreamFormat::Y4m, 8, H, deadline).unwrap();
    let e = cam.capture(&mut RgbImage::new(8, H)).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
    let msg = e.to_string();
    assert!(msg.contains("4x3") && msg.contains("8x3"), "{msg}");
}
