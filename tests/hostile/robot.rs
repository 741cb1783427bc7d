//! The robot's side, against the emulator on a pseudo-terminal run as a user runs it (`vmsr
//! create2 emulate` in its own process): the link path (principle 5), the cliff limit and
//! `create2 stop` (9), the camera's process group and y4m framing (10), errors that show the
//! link's counters (11), nonsense options (4, 12) and the emulator's fault switches (13).

use super::harness::{repo, vmsr, vmsr_with, Scratch};
use super::hil::Emulator;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A `vmsr run` config for a Create 2 on `port`, with `source` as its `[camera.source]`.
fn run_config(dir: &Scratch, port: &str, source: &str) -> PathBuf {
    let models = repo().join("models");
    dir.write(
        "run.toml",
        format!(
            "backend = \"create2\"\n\
             [robot]\nradius_m = 0.17\nstep_m = 0.40\nturn_deg = 30.0\n\
             [camera]\nheight_m = 1.20\npitch_deg = -15.0\nhfov_deg = 60.0\nwidth = 80\nheight = 60\n\
             source = {source}\n\
             [create2]\nport = {port:?}\n\
             [agent]\nmodels = {:?}\nz = \"affordance\"\naction = \"sample\"\nsteps = 408\nseed = 0\n",
            models.display().to_string()
        ),
    )
}

/// A folder of three 80x60 PNGs, replayed in a loop.
fn frames(dir: &Scratch) -> String {
    let folder = dir.path("frames");
    std::fs::create_dir_all(&folder).unwrap();
    for k in 0..3u8 {
        image::RgbImage::from_pixel(80, 60, image::Rgb([40 * k, 90, 160]))
            .save(folder.join(format!("{k:03}.png")))
            .unwrap();
    }
    format!(
        "{{ kind = \"folder\", path = {:?}, loop = true }}",
        folder.display().to_string()
    )
}

// Principle 5: nothing destroyed that we did not create.

#[test]
fn link_never_replaces_a_file_a_folder_or_a_link_to_one() {
    let dir = Scratch::new("robot-link");
    let file = dir.write("notes.txt", b"precious");
    let folder = dir.path("folder");
    std::fs::create_dir_all(folder.join("inside")).unwrap();
    let to_file = dir.path("to-file");
    std::os::unix::fs::symlink(&file, &to_file).unwrap();
    let before = dir.snapshot();
    let null = PathBuf::from("/dev/null");
    for (path, what) in [
        (&null, "a character device"),
        (&file, "a regular file"),
        (&folder, "a folder"),
        (&to_file, "a symlink to a file"),
    ] {
        let p = path.to_str().unwrap();
        vmsr(
            &dir.0,
            &["create2", "emulate", "--link", p, "--status-every", "0"],
        )
        .refused(&[p, what]);
    }
    assert_eq!(dir.snapshot(), before, "a path was changed");
    assert_eq!(std::fs::read_link(&to_file).unwrap(), file);
}

#[test]
fn link_of_an_emulator_killed_earlier_is_reused() {
    let dir = Scratch::new("robot-relink");
    let link = dir.path("create2");
    let first = Emulator::start_seeded(&link, 1, &[]);
    first.kill9();
    // The SIGKILLed emulator's link is left dangling; the next run takes it over.
    let second = Emulator::start_seeded(&link, 1, &[]);
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    drop(second);
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "a clean stop removes its own link"
    );
}

// Principle 9: safety.

/// Start, Safe and both wheels at 100 mm/s, as a process would leave them if killed mid-move.
fn leave_driving(port: &str) {
    use vmsr_runtime::create2::{Command as Oi, Connector, SerialConnector};
    let mut link = SerialConnector::new(port, 115_200).connect().unwrap();
    for cmd in [Oi::Start, Oi::Safe, Oi::drive_direct(100, 100).unwrap()] {
        link.write_all(&cmd.encode().unwrap()).unwrap();
        link.flush().unwrap();
        std::thread::sleep(Duration::from_millis(30));
    }
}

#[test]
fn create2_stop_stops_the_wheels_and_leaves_passive() {
    let dir = Scratch::new("robot-stop");
    let emulator = Emulator::start_seeded(&dir.path("create2"), 1, &[]);
    leave_driving(emulator.port());
    emulator.wait_for_status(&["mode Safe", "wheels 100/100"], Duration::from_secs(5));
    let o = vmsr(&dir.0, &["create2", "stop", "--port", emulator.port()]);
    o.succeeded();
    // The robot answered the query: the stop is confirmed, not assumed.
    assert!(o.stdout.contains("stop confirmed"), "{}", o.stdout);
    emulator.wait_for_status(&["mode Passive", "wheels 0/0"], Duration::from_secs(5));
}

#[test]
fn create2_stop_without_a_reply_says_it_is_not_confirmed() {
    // /dev/ptmx opens a fresh pseudo-terminal with nobody on its other side: the commands are
    // written, nothing answers. A service's ExecStopPost must not fail for a robot that is
    // off, so the status is 0, and the output says what is known.
    let dir = Scratch::new("robot-stop-no-reply");
    let o = vmsr(&dir.0, &["create2", "stop", "--port", "/dev/ptmx"]);
    o.succeeded();
    assert!(
        o.stdout.contains("not confirmed") && o.stdout.contains("no reply from the robot"),
        "{}",
        o.stdout
    );
    assert!(!o.stdout.contains("robot in Passive"), "{}", o.stdout);
    assert!(o.elapsed < Duration::from_secs(5), "{:?}", o.elapsed);
    // --help says what the exit status means.
    let help = vmsr(&dir.0, &["create2", "stop", "--help"]);
    help.succeeded();
    assert!(
        help.stdout.contains("not confirmed") && help.stdout.contains("ExecStopPost"),
        "{}",
        help.stdout
    );
}

#[test]
fn link_never_replaces_a_symlink_to_a_device_that_is_not_a_pty() {
    let dir = Scratch::new("robot-link-device");
    for device in ["/dev/null", "/dev/zero"] {
        let link = dir.path("dl3");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(device, &link).unwrap();
        let p = link.to_str().unwrap();
        vmsr(
            &dir.0,
            &["create2", "emulate", "--link", p, "--status-every", "0"],
        )
        .refused(&[p, device, "not a pseudo-terminal"]);
        assert_eq!(
            std::fs::read_link(&link).unwrap(),
            PathBuf::from(device),
            "the user's link was changed"
        );
    }
}

#[test]
fn create2_stop_names_a_port_that_is_not_there_or_not_a_terminal() {
    let dir = Scratch::new("robot-stop-bad");
    let missing = dir.path("ttyUSB9");
    let missing = missing.to_str().unwrap();
    vmsr(&dir.0, &["create2", "stop", "--port", missing]).refused(&[missing]);
    let file = dir.write("not-a-tty", b"x");
    let file = file.to_str().unwrap();
    vmsr(&dir.0, &["create2", "stop", "--port", file]).refused(&[file]);
    assert_eq!(std::fs::read(file).unwrap(), b"x");
    for device in ["/dev/null", "/dev/zero"] {
        vmsr(&dir.0, &["create2", "stop", "--port", device])
            .refused(&[device, "not a serial port"]);
        vmsr(
            &dir.0,
            &["create2", "probe", "--port", device, "--count", "1"],
        )
        .refused(&[device, "not a serial port"]);
    }
}

#[test]
fn a_cliff_on_every_action_ends_the_run_with_the_wheels_stopped() {
    let dir = Scratch::new("robot-cliff");
    let emulator = Emulator::start_seeded(&dir.path("create2"), 1, &["--cliff-at", "0"]);
    let source = frames(&dir);
    let config = run_config(&dir, emulator.port(), &source);
    let out = vmsr(&dir.0, &["run", "--config", config.to_str().unwrap()]);
    // A safety stop has its own status, 4, so that a service is not restarted into the cliff.
    out.no_crash();
    assert_eq!(out.code, Some(4), "{}", out.stderr);
    for name in ["error: safety stop", "cliff", "in a row", emulator.port()] {
        assert!(out.stderr.contains(name), "no `{name}` in {}", out.stderr);
    }
    assert!(out.elapsed < Duration::from_secs(45), "{:?}", out.elapsed);
    emulator.wait_for_status(&["wheels 0/0"], Duration::from_secs(5));
}

// Principle 10: processes and frames.

#[test]
fn a_camera_command_leaves_no_grandchild_behind() {
    let dir = Scratch::new("robot-group");
    // A robot that never answers, so the run fails after the camera has started.
    let emulator = Emulator::start_seeded(&dir.path("create2"), 1, &["--silence-at", "0"]);
    let pidfile = dir.path("grandchild.pid");
    let script = format!(
        "sleep 100 & echo $! > {}; exec sleep 100",
        pidfile.display()
    );
    let source = format!("{{ kind = \"command\", program = \"sh\", args = [\"-c\", {script:?}] }}");
    let config = run_config(&dir, emulator.port(), &source);
    vmsr(&dir.0, &["run", "--config", config.to_str().unwrap()]).refused(&[emulator.port()]);
    let pid = std::fs::read_to_string(&pidfile).expect("the camera script ran");
    let pid = pid.trim();
    // Gone, or dead and waiting for a reaper that is not ours (a container's init).
    let alive = || {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|s| s.rsplit(')').next().map(|r| r.trim().to_string()))
            .is_some_and(|state| !state.starts_with('Z'))
    };
    let start = Instant::now();
    while alive() && start.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(), "the camera's grandchild {pid} outlived the run");
}

#[test]
fn a_y4m_stream_of_another_size_or_cut_short_is_refused() {
    let dir = Scratch::new("robot-y4m");
    let emulator = Emulator::start_seeded(&dir.path("create2"), 1, &[]);
    let source = "{ kind = \"stdin\", format = \"y4m\" }";
    let config = run_config(&dir, emulator.port(), source);
    let config = config.to_str().unwrap();
    let mut big = b"YUV4MPEG2 W160 H120 F10:1 Ip A1:1 C420jpeg\nFRAME\n".to_vec();
    big.extend(std::iter::repeat_n(128, 160 * 120 * 3 / 2));
    vmsr_with(&dir.0, &["run", "--config", config], Some(&big)).refused(&["160x120", "80x60"]);
    let mut short = b"YUV4MPEG2 W80 H60 C420jpeg\nFRAME\n".to_vec();
    short.extend(std::iter::repeat_n(128, 1000));
    vmsr_with(&dir.0, &["run", "--config", config], Some(&short))
        .refused(&["frame 1", "got 1000 of 7200 bytes"]);
    let huge = b"YUV4MPEG2 W100000 H100000 C444\nFRAME\n".to_vec();
    vmsr_with(&dir.0, &["run", "--config", config], Some(&huge)).refused(&["W\"100000\""]);
    let endless = vec![b'Y'; 1 << 20];
    vmsr_with(&dir.0, &["run", "--config", config], Some(&endless))
        .refused(&["not a YUV4MPEG2 stream"]);
    let odd = b"YUV4MPEG2 W80 H60 C420p10\n".to_vec();
    vmsr_with(&dir.0, &["run", "--config", config], Some(&odd)).refused(&["C420p10"]);
    emulator.wait_for_status(&["wheels 0/0"], Duration::from_secs(5));
    let unknown = run_config(
        &dir,
        emulator.port(),
        "{ kind = \"stdin\", format = \"mjpeg\" }",
    );
    vmsr(&dir.0, &["run", "--config", unknown.to_str().unwrap()]).refused(&["mjpeg"]);
}

// Principles 11 and 13: the fault switches on the command line, and what the driver says.

#[test]
fn a_link_that_loses_every_byte_is_reported_with_the_parser_counters() {
    let dir = Scratch::new("robot-drop");
    let emulator = Emulator::start_seeded(&dir.path("create2"), 1, &["--drop", "0.3"]);
    let out = vmsr(
        &dir.0,
        &[
            "create2",
            "probe",
            "--port",
            emulator.port(),
            "--count",
            "1",
        ],
    );
    out.refused(&[
        emulator.port(),
        "good frames",
        "bad checksums",
        "stray bytes",
    ]);
    for debug in ["ParserStats", "Some(", "{ "] {
        assert!(
            !out.stderr.contains(debug),
            "Rust Debug shows: {}",
            out.stderr
        );
    }
}

#[test]
fn cliff_wheel_drop_and_mode_faults_show_in_the_probe() {
    let dir = Scratch::new("robot-faults");
    let emulator = Emulator::start_seeded(
        &dir.path("create2"),
        1,
        &[
            "--cliff-at",
            "0",
            "--cliff-sensors",
            "left,right",
            "--wheel-drop-at",
            "0",
            "--wheel-drop-side",
            "left",
            "--mode-off-by-one",
            "--corrupt",
            "0.001",
        ],
    );
    let out = vmsr(
        &dir.0,
        &[
            "create2",
            "probe",
            "--port",
            emulator.port(),
            "--count",
            "2",
        ],
    );
    out.succeeded();
    let line: serde_json::Value =
        serde_json::from_str(out.stdout.lines().last().expect("a probe line")).unwrap();
    assert_eq!(
        line["cliffs"],
        serde_json::json!([true, false, false, true]),
        "{line}"
    );
    assert_eq!(line["wheel_drops"]["left"], true, "{line}");
    assert_eq!(line["wheel_drops"]["right"], false, "{line}");
    // The driver measures the firmware's off-by-one after Start and corrects it.
    assert_eq!(line["mode"], "passive", "{line}");
}

// Principles 4 and 12: numbers that make no sense are refused by name.

#[test]
fn nonsense_robot_options_are_refused_by_name() {
    let dir = Scratch::new("robot-options");
    let cases: &[(&[&str], &str)] = &[
        (
            &["create2", "probe", "--port", "/dev/null", "--baud", "0"],
            "--baud",
        ),
        (
            &["create2", "probe", "--port", "/dev/null", "--baud", "9600"],
            "--baud",
        ),
        (
            &["create2", "probe", "--port", "/dev/null", "--baud", "19200"],
            "needs 115200",
        ),
        (
            &["create2", "probe", "--port", "/dev/null", "--every-ms", "0"],
            "--every-ms",
        ),
        (
            &["create2", "stop", "--port", "/dev/null", "--baud", "-1"],
            "--baud",
        ),
        (
            &["create2", "emulate", "--time-scale", "nan"],
            "--time-scale",
        ),
        (&["create2", "emulate", "--time-scale", "0"], "--time-scale"),
        (
            &["create2", "emulate", "--time-scale", "1e300"],
            "--time-scale",
        ),
        (&["create2", "emulate", "--radius", "-1"], "--radius"),
        (
            &["create2", "emulate", "--status-every", "inf"],
            "--status-every",
        ),
        (&["create2", "emulate", "--drop", "1.5"], "--drop"),
        (&["create2", "emulate", "--duplicate", "NaN"], "--duplicate"),
        (&["create2", "emulate", "--corrupt", "-0.1"], "--corrupt"),
        (
            &["create2", "emulate", "--hang-up-at", "-3"],
            "--hang-up-at",
        ),
        (
            &[
                "create2",
                "emulate",
                "--cliff-at",
                "1",
                "--cliff-sensors",
                "middle",
            ],
            "middle",
        ),
        (
            &["create2", "emulate", "--silence-for", "2"],
            "--silence-at",
        ),
        (&["create2", "emulate", "--text", "\u{e9}t\u{e9}"], "--text"),
        (&["create2", "emulate", "--start", "nan,0,0"], "--start"),
        (&["create2", "emulate", "--seed", "-5"], "--seed"),
        (
            &["create2", "probe", "--port", "/dev/null", "--count", "-1"],
            "--count",
        ),
    ];
    for (args, name) in cases {
        vmsr(&dir.0, args).refused(&[name]);
    }
}
