//! The deployment kit in `deploy/` (README, "Deployment"): the systemd unit passes
//! `systemd-analyze verify` and says what the binary's exit statuses mean, the udev rule is
//! well formed and names the Create 2's cable, every camera config loads with the real config
//! loader and its command is well formed (and, where ffmpeg is installed, produces frames the
//! real camera source reads), and `install.sh` refuses to run without root unless asked for a
//! dry run, which prints every path the unit and the configs rely on.
//!
//! Nothing here touches the machine: the unit is verified in a temporary folder, the install
//! script only ever runs with `--dry-run` or as an unprivileged user who is refused.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use vmsr_runtime::camera::{CameraSource, RobotCamera, StreamFormat};
use vmsr_runtime::config::{Backend, Config};
use vmsr_runtime::hal::Camera;

const VMSR: &str = env!("CARGO_BIN_EXE_vmsr");
/// Where the unit and install.sh put the binary.
const INSTALLED_VMSR: &str = "/usr/local/bin/vmsr";
/// The udev rule's name for the cable: the configs' port and the unit's ExecStopPost=.
const PORT: &str = "/dev/create2";
const CONFIG: &str = "/etc/vmsr/create2.toml";
const MODELS: &str = "/usr/local/share/vmsr/models";
const CAMERAS: [&str; 3] = ["uvc", "rpi-camera", "jetson-csi"];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn deploy(rel: &str) -> PathBuf {
    root().join("deploy").join(rel)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-deploy-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Whether `program` is on PATH.
fn have(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program} >/dev/null")])
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

fn output(cmd: &mut Command) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"))
}

fn text(out: &Output) -> String {
    format!(
        "status {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

// ---------------------------------------------------------------------------------------
// The systemd unit

/// `(section, key, value)` for every assignment of a unit file, comments and blank lines
/// skipped, backslash continuations joined.
fn unit_entries(text: &str) -> Vec<(String, String, String)> {
    let mut entries = Vec::new();
    let mut section = String::new();
    let mut pending = String::new();
    for raw in text.lines() {
        let line = raw.trim();
        if pending.is_empty() && (line.is_empty() || line.starts_with('#') || line.starts_with(';'))
        {
            continue;
        }
        if let Some(cont) = line.strip_suffix('\\') {
            pending.push_str(cont);
            pending.push(' ');
            continue;
        }
        let line = std::mem::take(&mut pending) + line;
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.to_string();
            continue;
        }
        let (key, value) = line
            .split_once('=')
            .unwrap_or_else(|| panic!("unit line without `=`: {line}"));
        entries.push((
            section.clone(),
            key.trim().to_string(),
            value.trim().to_string(),
        ));
    }
    entries
}

fn unit_value<'a>(entries: &'a [(String, String, String)], section: &str, key: &str) -> &'a str {
    let found: Vec<&str> = entries
        .iter()
        .filter(|(s, k, _)| s == section && k == key)
        .map(|(_, _, v)| v.as_str())
        .collect();
    assert_eq!(
        found.len(),
        1,
        "[{section}] {key}= should be set once: {found:?}"
    );
    found[0]
}

fn numbers(value: &str) -> BTreeSet<u32> {
    value
        .split_whitespace()
        .map(|n| {
            n.parse()
                .unwrap_or_else(|_| panic!("not an exit status: {n} in {value}"))
        })
        .collect()
}

/// Seconds of a systemd time span as this unit writes them: `15s`, `10min`, `90`.
fn seconds(value: &str) -> u64 {
    let split = value
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(value.len());
    let (n, unit) = value.split_at(split);
    let n: u64 = n
        .parse()
        .unwrap_or_else(|_| panic!("not a time span: {value}"));
    match unit {
        "" | "s" => n,
        "min" => n * 60,
        _ => panic!("time span {value}: write it in s or min"),
    }
}

fn unit_text() -> String {
    read(&deploy("systemd/vmsr.service"))
}

/// Runs `systemd-analyze verify` on `unit` (saved as `vmsr.service` in a folder of its own,
/// with the installed binary's path replaced by the one just built, so verify checks the
/// executables too). Returns the problems it reported about this unit: empty when none.
fn verify(unit: &str, name: &str) -> Vec<String> {
    let dir = temp_dir(name);
    let path = dir.join("vmsr.service");
    std::fs::write(&path, unit.replace(INSTALLED_VMSR, VMSR)).unwrap();
    let out = output(
        Command::new("systemd-analyze")
            .args(["verify", "--man=no"])
            .arg(&path)
            .current_dir(&dir),
    );
    // Warnings (an unknown key or section, a value that does not parse) leave the status at
    // 0, so every line that names this unit counts, whatever the status.
    let stderr = String::from_utf8_lossy(&out.stderr);
    let mut problems: Vec<String> = stderr
        .lines()
        .filter(|l| l.contains("vmsr.service"))
        .map(str::to_string)
        .collect();
    if !out.status.success() && problems.is_empty() {
        problems.push(text(&out));
    }
    let _ = std::fs::remove_dir_all(&dir);
    problems
}

#[test]
fn systemd_verifies_the_unit_and_catches_a_typo() {
    if !have("systemd-analyze") {
        if std::env::var("VMSR_SKIP_SYSTEMD").as_deref() == Ok("1") {
            eprintln!("systemd-analyze not found: skipped (VMSR_SKIP_SYSTEMD=1)");
            return;
        }
        panic!(
            "systemd-analyze not found: install systemd (`apt-get install systemd`) to verify \
             deploy/systemd/vmsr.service, or set VMSR_SKIP_SYSTEMD=1 to skip this check"
        );
    }
    let unit = unit_text();
    let problems = verify(&unit, "verify");
    assert!(
        problems.is_empty(),
        "systemd-analyze verify:\n{}",
        problems.join("\n")
    );
    // The check is only worth something if it fails on a broken unit.
    for (what, from, to) in [
        ("a misspelt key", "RestartSec=", "RestartSecs="),
        ("a misspelt section", "[Service]", "[Servce]"),
        ("a bad value", "RestartSec=15s", "RestartSec=fifteen"),
        (
            "a missing program",
            "ExecStopPost=-/usr/local/bin/vmsr",
            "ExecStopPost=/nonexistent/vmsr",
        ),
    ] {
        assert!(unit.contains(from), "{from} is not in the unit");
        let broken = unit.replacen(from, to, 1);
        let problems = verify(&broken, "broken");
        assert!(!problems.is_empty(), "verify did not catch {what} ({to})");
    }
}

#[test]
fn unit_exit_statuses_and_paths_match_the_binary() {
    let e = unit_entries(&unit_text());
    let v = |section: &str, key: &str| unit_value(&e, section, key);
    // The binary's exit statuses: 0 success, 1 error, 2 usage, 3 goto budget, 4 safety stop,
    // 5 low battery, 6 the robot's stop button, 130 SIGINT, 143 SIGTERM.
    assert_eq!(
        numbers(v("Service", "SuccessExitStatus")),
        BTreeSet::from([6, 130, 143])
    );
    assert_eq!(
        numbers(v("Service", "RestartPreventExitStatus")),
        BTreeSet::from([2, 4, 5])
    );
    assert_eq!(v("Service", "Restart"), "on-failure");
    assert_eq!(v("Service", "KillSignal"), "SIGTERM");
    let restart_s = seconds(v("Service", "RestartSec"));
    assert!((5..=300).contains(&restart_s), "RestartSec {restart_s} s");
    let stop_s = seconds(v("Service", "TimeoutStopSec"));
    assert!((5..=60).contains(&stop_s), "TimeoutStopSec {stop_s} s");
    let burst: u32 = v("Unit", "StartLimitBurst").parse().unwrap();
    assert!((1..=10).contains(&burst), "StartLimitBurst {burst}");
    assert!(seconds(v("Unit", "StartLimitIntervalSec")) >= restart_s * u64::from(burst));
    // Status 2 is what the binary gives a bad command line.
    let usage = output(Command::new(VMSR).args(["run", "--no-such-flag"]));
    assert_eq!(usage.status.code(), Some(2), "{}", text(&usage));

    assert_eq!(v("Service", "User"), "vmsr");
    let groups: BTreeSet<&str> = v("Service", "SupplementaryGroups")
        .split_whitespace()
        .collect();
    assert!(
        groups.contains("dialout") && groups.contains("video"),
        "{groups:?}"
    );
    assert_eq!(v("Service", "StateDirectory"), "vmsr");
    assert_eq!(v("Service", "WorkingDirectory"), "/var/lib/vmsr");

    // The commands: absolute paths only, and every flag one the binary has.
    let start: Vec<&str> = v("Service", "ExecStart").split_whitespace().collect();
    assert_eq!(start[..2], [INSTALLED_VMSR, "run"], "{start:?}");
    let after = |args: &[&str], flag: &str| -> String {
        let k = args.iter().position(|a| *a == flag);
        k.and_then(|k| args.get(k + 1))
            .unwrap_or_else(|| panic!("{flag} missing in {args:?}"))
            .to_string()
    };
    assert_eq!(after(&start, "--config"), CONFIG);
    assert!(
        after(&start, "--out").starts_with("/var/lib/vmsr/runs/"),
        "{start:?}"
    );
    let stop_line = v("Service", "ExecStopPost");
    let stop: Vec<&str> = stop_line
        .trim_start_matches('-')
        .split_whitespace()
        .collect();
    assert_eq!(stop[..3], [INSTALLED_VMSR, "create2", "stop"], "{stop:?}");
    assert_eq!(after(&stop, "--port"), PORT);
    for (args, help) in [
        (&start[1..], vec!["run"]),
        (&stop[1..], vec!["create2", "stop"]),
    ] {
        let out = output(Command::new(VMSR).args(&help).arg("--help"));
        let help_text = String::from_utf8_lossy(&out.stdout);
        for a in args.iter() {
            if a.starts_with("--") {
                assert!(
                    help_text.contains(&format!("{a} ")),
                    "vmsr {help:?} has no {a}"
                );
            } else if a.contains('/') {
                assert!(a.starts_with('/'), "relative path {a} in the unit");
            }
        }
    }
    // The device the unit waits for is the udev rule's name, escaped as systemd does.
    let device = format!("{}.device", PORT.trim_start_matches('/').replace('/', "-"));
    assert_eq!(v("Unit", "BindsTo"), device);
    assert_eq!(v("Unit", "After"), device);
}

// ---------------------------------------------------------------------------------------
// The udev rule

const MATCH_ONLY: &[&str] = &[
    "ACTION",
    "DEVPATH",
    "KERNEL",
    "KERNELS",
    "SUBSYSTEM",
    "SUBSYSTEMS",
    "DRIVER",
    "DRIVERS",
    "ATTRS",
    "TAGS",
    "TEST",
    "PROGRAM",
    "RESULT",
];
const ASSIGN_ONLY: &[&str] = &[
    "OWNER", "GROUP", "MODE", "RUN", "LABEL", "GOTO", "OPTIONS", "IMPORT",
];
/// Keys that may be matched or assigned.
const EITHER: &[&str] = &["NAME", "SYMLINK", "TAG", "ENV", "ATTR"];
/// Keys written with a `{name}` after them.
const WITH_NAME: &[&str] = &["ATTRS", "ATTR", "ENV", "TEST", "IMPORT", "RUN"];

#[derive(Debug, PartialEq)]
struct Pair {
    /// `ATTRS{idVendor}` as written.
    key: String,
    op: String,
    value: String,
}

/// One rule line as `KEY op "value"` pairs, or why it is not one.
fn udev_pairs(line: &str) -> Result<Vec<Pair>, String> {
    let mut pairs = Vec::new();
    let mut rest = line.trim();
    while !rest.is_empty() {
        let key_len = rest
            .find(|c: char| !(c.is_ascii_uppercase() || c == '_'))
            .ok_or_else(|| format!("no operator after {rest:?}"))?;
        let (base, mut tail) = rest.split_at(key_len);
        let mut key = base.to_string();
        if tail.starts_with('{') {
            let close = tail
                .find('}')
                .ok_or_else(|| format!("unclosed {{ in {rest:?}"))?;
            if !WITH_NAME.contains(&base) {
                return Err(format!("{base} takes no {{name}}"));
            }
            key.push_str(&tail[..=close]);
            tail = &tail[close + 1..];
        } else if matches!(base, "ATTRS" | "ATTR" | "ENV") {
            return Err(format!("{base} needs a {{name}}"));
        }
        let op = ["==", "!=", "+=", "-=", ":=", "="]
            .into_iter()
            .find(|op| tail.starts_with(op))
            .ok_or_else(|| format!("no operator after {key}"))?;
        let assign = !matches!(op, "==" | "!=");
        if MATCH_ONLY.contains(&base) && assign {
            return Err(format!("{key}{op}: {base} can only be matched (==, !=)"));
        }
        if ASSIGN_ONLY.contains(&base) && !assign {
            return Err(format!(
                "{key}{op}: {base} can only be assigned (=, +=, :=)"
            ));
        }
        if !MATCH_ONLY.contains(&base) && !ASSIGN_ONLY.contains(&base) && !EITHER.contains(&base) {
            return Err(format!("unknown key {key}"));
        }
        let tail = tail[op.len()..]
            .strip_prefix('"')
            .ok_or_else(|| format!("{key}{op}: the value must be in double quotes"))?;
        let end = tail
            .find('"')
            .ok_or_else(|| format!("{key}{op}: unterminated value"))?;
        pairs.push(Pair {
            key,
            op: op.to_string(),
            value: tail[..end].to_string(),
        });
        rest = tail[end + 1..].trim_start();
        if !rest.is_empty() {
            rest = rest
                .strip_prefix(',')
                .ok_or_else(|| format!("expected `,` before {rest:?}"))?
                .trim_start();
            if rest.is_empty() {
                return Err("a trailing comma".into());
            }
        }
    }
    Ok(pairs)
}

fn has(pairs: &[Pair], key: &str, op: &str, value: &str) -> bool {
    pairs
        .iter()
        .any(|p| p.key == key && p.op == op && p.value == value)
}

#[test]
fn udev_rule_names_the_ftdi_cable() {
    let path = deploy("udev/99-create2.rules");
    let mut rules = Vec::new();
    for (n, line) in read(&path).lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        assert!(
            !line.ends_with('\\'),
            "line {}: keep each rule on one line",
            n + 1
        );
        let pairs = udev_pairs(line).unwrap_or_else(|e| panic!("line {}: {e}: {line}", n + 1));
        rules.push(pairs);
    }
    let ftdi = |p: &[Pair]| {
        has(p, "ATTRS{idVendor}", "==", "0403") && has(p, "ATTRS{idProduct}", "==", "6015")
    };
    // Every rule is for the FT231X tty alone: nothing else on the machine is changed.
    for pairs in &rules {
        assert!(
            ftdi(pairs) && has(pairs, "SUBSYSTEM", "==", "tty"),
            "{pairs:?}"
        );
    }
    let name = PORT.trim_start_matches("/dev/");
    assert!(
        rules.iter().any(|p| has(p, "SYMLINK", "+=", name)
            && has(p, "GROUP", "=", "dialout")
            && has(p, "MODE", "=", "0660")
            && has(p, "TAG", "+=", "systemd")
            && !p.iter().any(|q| q.key == "ACTION")),
        "no rule gives the cable {PORT} (group dialout, mode 0660, tagged for systemd, on \
         every event): {rules:?}"
    );
    // The parser refuses what udev would misread or ignore.
    for bad in [
        r#"SUBSYSTEM="tty", SYMLINK+="create2""#,
        r#"SUBSYSTEM=="tty", GROUP=="dialout""#,
        r#"SUBSYSTEM=="tty", ATRS{idVendor}=="0403""#,
        r#"SUBSYSTEM=="tty" SYMLINK+="create2""#,
        r#"SUBSYSTEM=="tty", MODE=0660"#,
        r#"SUBSYSTEM=="tty", ATTRS=="0403""#,
    ] {
        assert!(udev_pairs(bad).is_err(), "accepted {bad}");
    }

    if !have("udevadm") {
        eprintln!("udevadm not found: `udevadm verify` skipped (the rule was parsed above)");
        return;
    }
    let help = output(Command::new("udevadm").args(["verify", "--help"]));
    if !help.status.success() {
        eprintln!("this udevadm has no `verify` (systemd < 253): skipped");
        return;
    }
    let mut cmd = Command::new("udevadm");
    cmd.arg("verify");
    if String::from_utf8_lossy(&help.stdout).contains("--no-style") {
        cmd.arg("--no-style");
    }
    let out = output(cmd.arg(&path));
    assert!(
        out.status.success(),
        "udevadm verify {}:\n{}",
        path.display(),
        text(&out)
    );
}

// ---------------------------------------------------------------------------------------
// The camera configs

fn camera_config(name: &str) -> Config {
    let path = deploy(&format!("camera/{name}.toml"));
    Config::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The config as JSON, less what the kit changes on purpose.
fn shared_part(config: &Config) -> serde_json::Value {
    let mut v = serde_json::to_value(config).unwrap();
    v["camera"]["source"] = serde_json::Value::Null;
    v["create2"]["port"] = serde_json::Value::Null;
    v["agent"]["models"] = serde_json::Value::Null;
    v
}

/// The value after `flag` among `words`.
fn value_of<'a>(words: &[&'a str], flag: &str) -> Option<&'a str> {
    let k = words.iter().position(|w| *w == flag)?;
    words.get(k + 1).copied()
}

/// Checks an ffmpeg command that writes YUV4MPEG2 of the config's size on standard output.
fn check_ffmpeg_y4m(words: &[&str], w: u32, h: u32, what: &str) {
    let formats: Vec<&str> = words
        .windows(2)
        .filter(|p| p[0] == "-f")
        .map(|p| p[1])
        .collect();
    assert_eq!(
        formats.last(),
        Some(&"yuv4mpegpipe"),
        "{what}: the output must be y4m"
    );
    assert_eq!(
        words.last(),
        Some(&"-"),
        "{what}: the output must be standard output (-)"
    );
    let filter = value_of(words, "-vf").unwrap_or_else(|| panic!("{what}: no -vf"));
    assert!(
        filter.ends_with(&format!("scale={w}:{h}")),
        "{what}: -vf {filter} does not end at the config's {w}x{h}"
    );
    let pix: Vec<&str> = words
        .windows(2)
        .filter(|p| p[0] == "-pix_fmt")
        .map(|p| p[1])
        .collect();
    assert_eq!(
        pix.last(),
        Some(&"yuv420p"),
        "{what}: output -pix_fmt yuv420p"
    );
    assert_eq!(
        value_of(words, "-loglevel"),
        Some("error"),
        "{what}: -loglevel error"
    );
}

const SHELL_SYNTAX: &[&str] = &["|", ">", "<", ";", "&&", "||", "$(", "`", "2>"];

#[test]
fn camera_configs_load_and_their_commands_are_well_formed() {
    let mut found: Vec<String> = std::fs::read_dir(deploy("camera"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    found.sort();
    let mut expected: Vec<String> = CAMERAS.iter().map(|s| s.to_string()).collect();
    expected.sort();
    assert_eq!(
        found, expected,
        "deploy/camera/ and install.sh's --camera choices"
    );

    let shipped = Config::load(&root().join("firmware_config/create2.toml")).unwrap();
    for name in CAMERAS {
        let c = camera_config(name);
        assert_eq!(c.backend, Backend::Create2, "{name}");
        assert_eq!(
            c.create2.as_ref().unwrap().port,
            PORT,
            "{name}: [create2] port"
        );
        assert_eq!(c.agent.models, Path::new(MODELS), "{name}: [agent] models");
        // Everything else is the shipped robot config's, so the kit cannot drift from it.
        assert_eq!(
            shared_part(&c),
            shared_part(&shipped),
            "{name} vs firmware_config/create2.toml"
        );
        let (w, h) = (c.camera.width, c.camera.height);
        let CameraSource::Command {
            program,
            args,
            format,
            deadline_ms,
        } = &c.camera.source
        else {
            panic!(
                "{name}: expected a command camera, got {:?}",
                c.camera.source.kind()
            );
        };
        assert_eq!(
            *format,
            StreamFormat::Y4m,
            "{name}: format = \"y4m\" (sized, framed)"
        );
        assert!(
            *deadline_ms >= 500,
            "{name}: a cold camera needs more than {deadline_ms} ms"
        );
        let words: Vec<&str> = args.iter().map(String::as_str).collect();
        match program.rsplit('/').next().unwrap() {
            "sh" => {
                assert_eq!(args.len(), 2, "{name}: sh -c SCRIPT");
                assert_eq!(args[0], "-c", "{name}");
                let out = output(Command::new("sh").args(["-n", "-c", &args[1]]));
                assert!(out.status.success(), "{name}: sh -n:\n{}", text(&out));
                let stages: Vec<&str> = args[1].split('|').map(str::trim).collect();
                assert_eq!(stages.len(), 2, "{name}: camera | ffmpeg");
                let first: Vec<&str> = stages[0].split_whitespace().collect();
                let last: Vec<&str> = stages[1].split_whitespace().collect();
                assert_eq!(first[0], "rpicam-vid", "{name}");
                assert_eq!(last[..2], ["exec", "ffmpeg"], "{name}: exec the last stage");
                check_ffmpeg_y4m(&last, w, h, name);
                // Raw frames carry no size: both ends must agree on it and on the rate.
                let size = format!(
                    "{}x{}",
                    value_of(&first, "--width").unwrap(),
                    value_of(&first, "--height").unwrap()
                );
                assert_eq!(value_of(&first, "--codec"), Some("yuv420"), "{name}");
                assert_eq!(value_of(&first, "-o"), Some("-"), "{name}: rpicam-vid -o -");
                assert_eq!(
                    value_of(&last, "-video_size"),
                    Some(size.as_str()),
                    "{name}"
                );
                assert_eq!(
                    value_of(&last, "-framerate"),
                    value_of(&first, "--framerate"),
                    "{name}: frame rates"
                );
                assert_eq!(
                    value_of(&last, "-pix_fmt"),
                    Some("yuv420p"),
                    "{name}: input"
                );
                assert_eq!(
                    value_of(&last, "-i"),
                    Some("-"),
                    "{name}: ffmpeg reads the pipe"
                );
            }
            "ffmpeg" => {
                for a in &words {
                    assert!(!SHELL_SYNTAX.contains(a), "{name}: {a} is not a shell here");
                }
                check_ffmpeg_y4m(&words, w, h, name);
                assert_eq!(
                    value_of(&words, "-f"),
                    Some("v4l2"),
                    "{name}: input -f v4l2"
                );
                assert!(
                    value_of(&words, "-i").unwrap().starts_with("/dev/"),
                    "{name}"
                );
            }
            "gst-launch-1.0" => {
                for a in &words {
                    assert!(!SHELL_SYNTAX.contains(a), "{name}: {a} is not a shell here");
                }
                // Without -q, gst-launch prints its progress into the video on stdout.
                assert_eq!(words[0], "-q", "{name}: gst-launch-1.0 -q");
                let elements: Vec<Vec<&str>> = words[1..]
                    .split(|w| *w == "!")
                    .map(|e| e.to_vec())
                    .collect();
                assert!(
                    elements.iter().all(|e| !e.is_empty()),
                    "{name}: an empty element"
                );
                assert_eq!(elements[0][0], "nvarguscamerasrc", "{name}");
                let n = elements.len();
                assert_eq!(
                    elements[n - 1],
                    ["fdsink", "fd=1"],
                    "{name}: to standard output"
                );
                assert_eq!(elements[n - 2], ["y4menc"], "{name}: y4m");
                let caps = elements[n - 3].join(" ");
                assert!(
                    caps.starts_with("video/x-raw,")
                        && caps.contains(&format!("width={w},height={h}")),
                    "{name}: the caps before y4menc ({caps}) must be the config's {w}x{h}"
                );
                assert!(
                    words.iter().any(|w| w.contains("format=I420")),
                    "{name}: 4:2:0 for y4m"
                );
            }
            other => panic!("{name}: no check for program {other}"),
        }
    }
}

/// Frames from a camera source: three, each of the config's size and not one flat colour.
fn read_frames(source: &CameraSource, w: u32, h: u32, name: &str) {
    let mut camera = RobotCamera::open(source, w, h).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut frame = image::RgbImage::new(1, 1);
    for n in 0..3 {
        camera
            .capture(&mut frame)
            .unwrap_or_else(|e| panic!("{name}: frame {n}: {e}"));
        assert_eq!(frame.dimensions(), (w, h), "{name}");
        let first = frame.get_pixel(0, 0);
        assert!(
            frame.pixels().any(|p| p != first),
            "{name}: frame {n} is one colour"
        );
    }
}

/// Where ffmpeg is installed: the configs' ffmpeg arguments, fed a test picture in place of
/// the camera, produce a stream the real camera source reads at the configured size. The Pi
/// camera's script runs as written, with a stand-in `rpicam-vid` (raw 4:2:0 frames of the
/// size and rate it is asked for) first on PATH.
#[test]
fn camera_commands_produce_frames_where_ffmpeg_is_installed() {
    if !have("ffmpeg") {
        eprintln!("ffmpeg not found: the camera commands were only checked statically");
        return;
    }
    let dir = temp_dir("cameras");
    let fake = dir.join("rpicam-vid");
    std::fs::write(
        &fake,
        "#!/bin/sh\n\
         # A stand-in for rpicam-vid: raw YUV 4:2:0 of the size and rate asked for, on stdout.\n\
         w=640 h=480 r=30\n\
         while [ $# -gt 0 ]; do\n\
         case $1 in --width) w=$2; shift ;; --height) h=$2; shift ;; --framerate) r=$2; shift ;; esac\n\
         shift\n\
         done\n\
         exec ffmpeg -nostdin -loglevel error -re -f lavfi -i \"testsrc=size=${w}x${h}:rate=${r}\" \
         -pix_fmt yuv420p -f rawvideo -\n",
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();

    let rpi = camera_config("rpi-camera");
    let CameraSource::Command {
        program,
        args,
        format,
        deadline_ms,
    } = &rpi.camera.source
    else {
        panic!("rpi-camera: not a command camera");
    };
    let script = format!("PATH='{}':\"$PATH\"; {}", dir.display(), args[1]);
    let source = CameraSource::Command {
        program: program.clone(),
        args: vec!["-c".into(), script],
        format: *format,
        deadline_ms: *deadline_ms,
    };
    read_frames(&source, rpi.camera.width, rpi.camera.height, "rpi-camera");

    // The webcam: its input (-f v4l2 ... -i DEVICE) replaced by a test picture, the rest as is.
    let uvc = camera_config("uvc");
    let CameraSource::Command {
        program,
        args,
        format,
        deadline_ms,
    } = &uvc.camera.source
    else {
        panic!("uvc: not a command camera");
    };
    let input = args.iter().position(|a| a == "-f").unwrap();
    let device = args.iter().position(|a| a == "-i").unwrap() + 1;
    let mut replaced: Vec<String> = args[..input].to_vec();
    replaced.extend(["-re", "-f", "lavfi", "-i", "testsrc=size=640x480:rate=30"].map(String::from));
    replaced.extend(args[device + 1..].iter().cloned());
    let source = CameraSource::Command {
        program: program.clone(),
        args: replaced,
        format: *format,
        deadline_ms: *deadline_ms,
    };
    read_frames(&source, uvc.camera.width, uvc.camera.height, "uvc");
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------
// install.sh

fn install_sh() -> PathBuf {
    deploy("install.sh")
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() == 0 }
}

/// `cmd` as the unprivileged user nobody when this test runs as root, else as it is.
fn unprivileged(program: &Path) -> Command {
    if is_root() {
        assert!(
            have("setpriv"),
            "running as root: setpriv (util-linux) is needed to run install.sh unprivileged"
        );
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(program);
        c
    } else {
        Command::new(program)
    }
}

#[test]
fn install_script_parses_refuses_without_root_and_dry_runs() {
    let script = install_sh();
    let out = output(Command::new("bash").arg("-n").arg(&script));
    assert!(out.status.success(), "bash -n install.sh:\n{}", text(&out));
    let body = read(&script);
    assert!(
        body.starts_with("#!/usr/bin/env bash\n"),
        "install.sh: a bash shebang first"
    );
    assert!(
        body.contains("\nset -euo pipefail\n"),
        "install.sh: set -euo pipefail"
    );

    // Without root and without --dry-run: refused before anything is done. A copy in a
    // folder of its own, readable by anyone, so an unprivileged user can run it wherever the
    // repository is; it is refused before it looks for anything beside it.
    use std::os::unix::fs::PermissionsExt;
    let dir = temp_dir("install");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    let copy = dir.join("install.sh");
    std::fs::write(&copy, &body).unwrap();
    std::fs::set_permissions(&copy, std::fs::Permissions::from_mode(0o755)).unwrap();
    let refused = output(&mut unprivileged(&copy));
    assert_eq!(refused.status.code(), Some(1), "{}", text(&refused));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("must run as root") && stderr.contains("--dry-run"),
        "{stderr}"
    );
    assert!(
        refused.stdout.is_empty(),
        "it did something:\n{}",
        text(&refused)
    );
    let _ = std::fs::remove_dir_all(&dir);

    // --dry-run, for each camera: prints every change, makes none.
    let installed_before = Path::new(INSTALLED_VMSR).exists();
    for camera in CAMERAS {
        let out =
            output(Command::new(&script).args(["--dry-run", "--camera", camera, "--binary", VMSR]));
        assert!(
            out.status.success(),
            "--dry-run --camera {camera}:\n{}",
            text(&out)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let step = |needle: &str| {
            assert!(
                stdout
                    .lines()
                    .any(|l| l.starts_with('+') && l.contains(needle)),
                "--dry-run --camera {camera} does not {needle}:\n{stdout}"
            )
        };
        step(&format!("{VMSR} {INSTALLED_VMSR}"));
        step("deploy/systemd/vmsr.service /etc/systemd/system/vmsr.service");
        step("deploy/udev/99-create2.rules /etc/udev/rules.d/99-create2.rules");
        for model in [
            "inverse.onnx",
            "affordance.onnx",
            "subroutine.onnx",
            "pointgoal/meta.onnx",
        ] {
            step(&format!("{MODELS}/{model}"));
        }
        step("usermod --append --groups dialout,video vmsr");
        step("systemctl daemon-reload");
        step("udevadm control --reload");
        if Path::new(CONFIG).exists() {
            assert!(stdout.contains(&format!("kept {CONFIG}")), "{stdout}");
        } else {
            step(&format!("deploy/camera/{camera}.toml {CONFIG}"));
        }
        assert!(
            !stdout.contains("systemctl enable"),
            "install.sh must not enable the robot"
        );
    }
    assert_eq!(
        Path::new(INSTALLED_VMSR).exists(),
        installed_before,
        "--dry-run installed"
    );
    for bad in [
        vec!["--dry-run", "--camera", "../x"],
        vec!["--dry-run", "--bogus"],
    ] {
        let out = output(Command::new(&script).args(&bad));
        assert_eq!(out.status.code(), Some(2), "{bad:?}:\n{}", text(&out));
    }

    // And --dry-run works for an unprivileged user too, where that user can read the tree.
    let mut readable = Command::new("sh");
    readable
        .args(["-c", "test -r \"$0\" && test -x \"$1\""])
        .arg(&script)
        .arg(VMSR);
    let can_read = if is_root() {
        let mut as_nobody = Command::new("setpriv");
        as_nobody
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(readable.get_program())
            .args(readable.get_args());
        output(&mut as_nobody).status.success()
    } else {
        output(&mut readable).status.success()
    };
    if can_read {
        let out = output(unprivileged(&script).args(["--dry-run", "--binary", VMSR]));
        assert!(
            out.status.success(),
            "unprivileged --dry-run:\n{}",
            text(&out)
        );
    } else {
        eprintln!("the tree is not readable by nobody: unprivileged --dry-run skipped");
    }
}

#[test]
fn bringup_and_readme_name_the_kit() {
    let bringup = read(&deploy("BRINGUP.md"));
    for needle in [
        "vmsr create2 probe --port /dev/create2",
        "vmsr create2 stop --port /dev/create2",
        "--steps 20",
        "journalctl -u vmsr -f",
        "systemctl stop vmsr",
        "cargo build --profile robot --no-default-features -p vmsr",
        "step_m",
        "turn_deg",
    ] {
        assert!(
            bringup.contains(needle),
            "deploy/BRINGUP.md does not say {needle}"
        );
    }
    // The camera commands to run by hand are the configs' own, as a shell reads them.
    for name in CAMERAS {
        let c = camera_config(name);
        let CameraSource::Command { program, args, .. } = &c.camera.source else {
            panic!("{name}: not a command camera");
        };
        let line = match program.as_str() {
            "/bin/sh" => format!("{program} -c '{}'", args[1]),
            _ => std::iter::once(program.clone())
                .chain(args.iter().map(|a| {
                    if a.contains(['(', ')']) {
                        format!("'{a}'")
                    } else {
                        a.clone()
                    }
                }))
                .collect::<Vec<_>>()
                .join(" "),
        };
        assert!(
            bringup.contains(&line),
            "deploy/BRINGUP.md step 2 does not have {name}'s command as in its config:\n{line}"
        );
    }
    let readme = read(&root().join("README.md"));
    assert!(
        readme.contains("## Deployment"),
        "README.md has no Deployment section"
    );
    for file in [
        "deploy/BRINGUP.md",
        "deploy/install.sh",
        "deploy/systemd/vmsr.service",
        "deploy/udev/99-create2.rules",
        "deploy/camera/",
    ] {
        assert!(readme.contains(file), "README.md does not name {file}");
        assert!(root().join(file).exists(), "{file} is named but missing");
    }
}
