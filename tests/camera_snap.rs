//! `vmsr camera snap` end to end: the simulator's camera (firmware_config/sim.toml), a command
//! camera fed a YUV4MPEG2 file and a folder camera of another size each give the frame the
//! models get; a camera that fails, times out or is missing is an error (exit 1) that names
//! it and writes nothing; and the shipped reference picture is what the simulator renders
//! today with the trained camera.

use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh scratch folder, resolved (the temp folder may itself be a link).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-camera-snap-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::canonicalize(&dir).unwrap()
}

fn vmsr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn snap(config: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "camera",
        "snap",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    vmsr(&args)
}

fn png(path: &Path) -> RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
}

/// A robot config (`backend = "create2"`, a port snap never opens) with a `w` x `h` camera
/// whose `[camera.source]` table is `source`, and the shipped models.
fn robot_config(dir: &Path, w: u32, h: u32, source: &str) -> PathBuf {
    let models = root().join("models");
    let text = format!(
        "backend = \"create2\"\n\
         [robot]\nradius_m = 0.17\nstep_m = 0.40\nturn_deg = 30.0\n\
         [camera]\nheight_m = 1.2\npitch_deg = -15.0\nhfov_deg = 60.0\nwidth = {w}\nheight = {h}\n\
         {source}\n\
         [create2]\nport = \"/dev/vmsr-test-no-such-port\"\n\
         [agent]\nmodels = {:?}\nz = \"affordance\"\naction = \"sample\"\nsteps = 10\nseed = 0\n",
        models.display().to_string()
    );
    let path = dir.join("robot.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The checks every good snap passes: the files, their sizes, and what it printed.
fn check_written(out: &Path, result: &Output) -> RgbImage {
    assert!(result.status.success(), "{}", text(result));
    let stdout = String::from_utf8_lossy(&result.stdout);
    for name in ["snap.png", "snap-x4.png", "compare.png"] {
        assert!(
            stdout.contains(&format!("wrote {}", out.join(name).display())),
            "{stdout}"
        );
    }
    assert!(stdout.contains("row 11.4 of 60"), "the hint: {stdout}");
    let seen = png(&out.join("snap.png"));
    assert_eq!(seen.dimensions(), (80, 60), "the models' input size");
    let big = png(&out.join("snap-x4.png"));
    assert_eq!(big.dimensions(), (320, 240));
    assert_eq!(
        big.get_pixel(4 * 17 + 3, 4 * 23 + 1),
        seen.get_pixel(17, 23)
    );
    let compare = png(&out.join("compare.png"));
    assert_eq!(compare.dimensions(), (2 * 320 + 8, 240), "snap | reference");
    // Off the drawn lines both halves are the pictures, enlarged.
    let reference = png(&root().join("models/reference-view.png"));
    assert_eq!(
        compare.get_pixel(4 * 3 + 1, 4 * 55 + 1),
        seen.get_pixel(3, 55)
    );
    assert_eq!(
        compare.get_pixel(328 + 4 * 3 + 1, 4 * 55 + 1),
        reference.get_pixel(3, 55)
    );
    seen
}

#[test]
fn the_simulators_camera_snaps_the_runs_first_frame_at_model_size() {
    use vmsr_runtime::config::Config;
    use vmsr_sim::render::{CameraModel, Renderer};
    let dir = scratch("sim");
    let out = dir.join("snap");
    let config_path = root().join("firmware_config/sim.toml");
    let result = snap(&config_path, &out, &["--frames", "3"]);
    let seen = check_written(&out, &result);
    assert!(
        String::from_utf8_lossy(&result.stdout).contains("3 frames, the last kept"),
        "{}",
        text(&result)
    );
    // What `vmsr run` sees first: the start pose of its seed, rendered by its camera.
    let config = Config::load(&config_path).unwrap();
    let building = Arc::new(vmsr_sim::splits::building(&config.sim.building).unwrap());
    let start =
        vmsr_sim::eval::start_pose(&building, config.robot.radius_m, config.agent.seed).unwrap();
    let renderer = Renderer::new(building, CameraModel::from(&config.camera)).unwrap();
    let mut frame = RgbImage::new(1, 1);
    renderer.render(&start, &mut frame);
    assert!(seen == frame, "snap.png is not the rendered start frame");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_command_camera_of_y4m_snaps_the_decoded_frame() {
    let dir = scratch("y4m");
    // One 80x60 frame, 4:4:4 full range with neutral chroma: each pixel's grey is its Y.
    let luma = |x: u32, y: u32| ((x * 3 + y * 2) % 256) as u8;
    let mut bytes = b"YUV4MPEG2 W80 H60 F10:1 Ip A1:1 C444 XCOLORRANGE=FULL\nFRAME\n".to_vec();
    for y in 0..60 {
        bytes.extend((0..80).map(|x| luma(x, y)));
    }
    bytes.extend(std::iter::repeat_n(128u8, 2 * 80 * 60));
    let file = dir.join("frame.y4m");
    std::fs::write(&file, &bytes).unwrap();
    let source = format!(
        "[camera.source]\nkind = \"command\"\nprogram = \"cat\"\nargs = [{:?}]\n\
         format = \"y4m\"\ndeadline_ms = 2000\n",
        file.display().to_string()
    );
    let config = robot_config(&dir, 80, 60, &source);
    let out = dir.join("snap");
    let result = snap(&config, &out, &[]);
    let seen = check_written(&out, &result);
    let expected = RgbImage::from_fn(80, 60, |x, y| {
        let v = luma(x, y);
        Rgb([v, v, v])
    });
    assert!(seen == expected, "snap.png is not the stream's frame");
    assert!(
        String::from_utf8_lossy(&result.stdout).contains("camera: command `cat "),
        "{}",
        text(&result)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_folder_camera_of_another_size_snaps_the_last_frame_resized_as_the_models_get_it() {
    let dir = scratch("folder");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let picture = |k: u32| {
        RgbImage::from_fn(160, 120, move |x, y| {
            Rgb([(x + 40 * k) as u8, (y * 2) as u8, ((x ^ y) * 5) as u8])
        })
    };
    for k in 0..3 {
        picture(k).save(frames.join(format!("{k:03}.png"))).unwrap();
    }
    let source = format!(
        "[camera.source]\nkind = \"folder\"\npath = {:?}\n",
        frames.display().to_string()
    );
    let config = robot_config(&dir, 160, 120, &source);
    let out = dir.join("snap");
    let result = snap(&config, &out, &["--frames", "3"]);
    let seen = check_written(&out, &result);
    // The camera delivers 160x120; the models' preprocessing resizes (Triangle) to 80x60.
    let expected =
        image::imageops::resize(&picture(2), 80, 60, image::imageops::FilterType::Triangle);
    assert!(
        seen == expected,
        "snap.png is not the last image as the models get it"
    );
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        stdout.contains("160x120, the models' input 80x60"),
        "{stdout}"
    );
    // Asking for more frames than the folder holds is the camera ending: an error.
    let result = snap(&config, &dir.join("more"), &["--frames", "4"]);
    assert_eq!(result.status.code(), Some(1), "{}", text(&result));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        stderr.contains("frame 4 of 4") && stderr.contains("replay finished"),
        "{stderr}"
    );
    assert!(!dir.join("more").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A snap that must fail with status 1, `expect` in its message, and leave `out` unmade.
fn refused(config: &Path, out: &Path, expect: &[&str]) {
    let result = snap(config, out, &[]);
    assert_eq!(result.status.code(), Some(1), "{}", text(&result));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.starts_with("error: "), "{stderr}");
    for e in expect {
        assert!(stderr.contains(e), "expected {e:?} in: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists(), "{} was made", out.display());
}

#[test]
fn a_camera_that_fails_or_times_out_or_is_missing_is_an_error_and_writes_nothing() {
    let dir = scratch("fails");
    let out = dir.join("snap");
    let command = |program: &str, args: &str, deadline_ms: u32| {
        format!(
            "[camera.source]\nkind = \"command\"\nprogram = \"{program}\"\nargs = {args}\n\
             format = \"y4m\"\ndeadline_ms = {deadline_ms}\n"
        )
    };
    // A camera command that exits: its line, its status and what it said.
    let source = command(
        "sh",
        r#"["-c", "echo no such camera /dev/video9 >&2; exit 3"]"#,
        2000,
    );
    refused(
        &robot_config(&dir, 80, 60, &source),
        &out,
        &[
            "camera command `sh -c 'echo no such camera",
            "disconnected",
            "exit status: 3",
            "no such camera /dev/video9",
        ],
    );
    // One that never writes a frame: the deadline, asked as often as `vmsr run` asks.
    let source = command("sleep", r#"["30"]"#, 100);
    refused(
        &robot_config(&dir, 80, 60, &source),
        &out,
        &[
            "camera command `sleep 30`",
            "no new frame within 100 ms",
            "asked 3 times",
        ],
    );
    // A program that is not there.
    let source = command("vmsr-test-no-such-camera-program", "[]", 200);
    refused(
        &robot_config(&dir, 80, 60, &source),
        &out,
        &["cannot start camera program `vmsr-test-no-such-camera-program`"],
    );
    // No [camera.source] at all on a real robot.
    refused(
        &robot_config(&dir, 80, 60, ""),
        &out,
        &["robot.toml", "no camera configured", "deploy/camera/"],
    );
    // An earlier snap's pictures stay when a later one fails.
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    RgbImage::from_pixel(80, 60, Rgb([9, 99, 199]))
        .save(frames.join("a.png"))
        .unwrap();
    let folder = format!(
        "[camera.source]\nkind = \"folder\"\npath = {:?}\n",
        frames.display().to_string()
    );
    let good = robot_config(&dir, 80, 60, &folder);
    check_written(&out, &snap(&good, &out, &[]));
    let before = std::fs::read(out.join("snap.png")).unwrap();
    let result = snap(&robot_config(&dir, 80, 60, &source), &out, &[]);
    assert_eq!(result.status.code(), Some(1), "{}", text(&result));
    assert_eq!(std::fs::read(out.join("snap.png")).unwrap(), before);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_output_that_breaks_the_rules_is_refused_before_the_camera_starts() {
    let dir = scratch("outputs");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    RgbImage::from_pixel(80, 60, Rgb([1, 2, 3]))
        .save(frames.join("a.png"))
        .unwrap();
    let source = format!(
        "[camera.source]\nkind = \"folder\"\npath = {:?}\n",
        frames.display().to_string()
    );
    let config = robot_config(&dir, 80, 60, &source);
    // Into the camera's own folder (an input).
    let result = snap(&config, &frames, &[]);
    assert_eq!(result.status.code(), Some(1), "{}", text(&result));
    assert!(
        String::from_utf8_lossy(&result.stderr).contains("is one of the inputs"),
        "{}",
        text(&result)
    );
    assert_eq!(std::fs::read_dir(&frames).unwrap().count(), 1);
    // A file where the folder should be.
    let file = dir.join("file");
    std::fs::write(&file, "x").unwrap();
    let result = snap(&config, &file, &[]);
    assert_eq!(result.status.code(), Some(1), "{}", text(&result));
    assert!(
        String::from_utf8_lossy(&result.stderr).contains("--out"),
        "{}",
        text(&result)
    );
    // A link where a picture goes.
    let out = dir.join("linked");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink(dir.join("elsewhere.png"), out.join("compare.png")).unwrap();
    let result = snap(&config, &out, &[]);
    assert_eq!(result.status.code(), Some(1), "{}", text(&result));
    assert!(
        String::from_utf8_lossy(&result.stderr).contains("symbolic link"),
        "{}",
        text(&result)
    );
    assert!(!out.join("snap.png").exists() && !dir.join("elsewhere.png").exists());
    // Bad usage is clap's status.
    let result = vmsr(&["camera", "snap", "--frames", "0"]);
    assert_eq!(result.status.code(), Some(2), "{}", text(&result));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The reference picture `camera snap` puts beside every snap: the command in
/// src/cli/camera.rs (and README) must make it byte for byte, so it cannot go stale.
#[test]
fn the_shipped_reference_view_is_what_the_simulator_renders_for_the_trained_camera() {
    use vmsr_runtime::config::Config;
    use vmsr_sim::render::CameraModel;
    let dir = scratch("reference");
    let result = vmsr(&[
        "sim",
        "view",
        "--building",
        "test",
        "--x",
        "9.625",
        "--y",
        "30.125",
        "--heading",
        "0",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(result.status.success(), "{}", text(&result));
    let made = std::fs::read(dir.join("first-person-model-size.png")).unwrap();
    let shipped = std::fs::read(root().join("models/reference-view.png")).unwrap();
    assert!(
        made == shipped,
        "models/reference-view.png is stale: remake it with the command in src/cli/camera.rs"
    );
    // It was rendered with the trained camera, the one snap's lines are drawn for.
    let config = Config::load(&root().join("firmware_config/sim.toml")).unwrap();
    let camera = CameraModel::from(&config.camera);
    assert_eq!(
        (
            camera.height_m,
            camera.pitch_deg,
            camera.hfov_deg,
            camera.width,
            camera.height
        ),
        (1.2, -15.0, 60.0, 80, 60)
    );
    assert!((camera.horizon_row() - 11.44).abs() < 0.01);
    let _ = std::fs::remove_dir_all(&dir);
}
