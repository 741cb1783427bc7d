//! Shared scaffolding for the tests that run `vmsr` as a user runs it against `vmsr create2
//! emulate` on a pseudo-terminal: the binary with the tests' environment, the emulator in its
//! own process with its status lines (mode and wheels) collected, a `vmsr run` config for a
//! Create 2 on its link replaying three PNGs, and bounded waits. Included from each test binary
//! with `#[path = "support/hil.rs"] mod hil;`; not every binary uses every helper.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The repository's root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `vmsr` binary, two worker threads, no backtraces.
pub fn vmsr() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_vmsr"));
    cmd.env("RAYON_NUM_THREADS", "2")
        .env_remove("RUST_BACKTRACE");
    cmd
}

/// Polls `ok` until it holds; the test fails after `limit`.
pub fn wait_until(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends `signal` to our own child, by its id.
pub fn signal(child: &Child, signal: libc::c_int) {
    // SAFETY: kill(2) on the id of a child we started and have not waited for.
    let r = unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    assert_eq!(r, 0, "kill: {}", std::io::Error::last_os_error());
}

/// Waits for a child; after `limit` it is killed and the test fails, saying `what` did not end.
pub fn wait_bounded(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits (bounded) for a child and returns its status and standard error.
pub fn finish(mut child: Child, limit: Duration) -> (ExitStatus, String) {
    let status = wait_bounded(&mut child, limit, "vmsr (after the signal)");
    let mut err = String::new();
    if let Some(mut stderr) = child.stderr.take() {
        let _ = stderr.read_to_string(&mut err);
    }
    (status, err)
}

/// Runs `cmd` to its end, killed (and the test failed) after `limit`.
pub fn bounded(mut cmd: Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_bounded(&mut child, limit, &format!("{cmd:?}"));
    child.wait_with_output().unwrap()
}

/// A run folder's `summary.json`.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("a summary.json");
    serde_json::from_str(&text).unwrap()
}

/// `vmsr create2 emulate` on a link, its stderr status lines collected; SIGTERM on drop (a
/// kill if it has not ended 5 s later).
pub struct Emulator {
    child: Option<Child>,
    pub link: PathBuf,
    status: Arc<Mutex<Vec<String>>>,
}

impl Emulator {
    /// The emulator of the `test` building, seed 2, with `extra` options (fault switches).
    pub fn start(link: &Path, extra: &[&str]) -> Emulator {
        Emulator::start_seeded(link, 2, extra)
    }

    /// As `start`, with `seed`; returns once the emulator says (`link PATH` on its standard
    /// output) that the link points at its pty.
    pub fn start_seeded(link: &Path, seed: u64, extra: &[&str]) -> Emulator {
        let mut child = vmsr()
            .args(["create2", "emulate", "--building", "test", "--seed"])
            .arg(seed.to_string())
            .args(["--time-scale", "4", "--status-every", "0.1", "--link"])
            .arg(link)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the emulator");
        let status = Arc::new(Mutex::new(Vec::new()));
        let lines = Arc::clone(&status);
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                lines.lock().unwrap().push(line);
            }
        });
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if line.starts_with("link ") {
                    let _ = tx.send(());
                }
            }
        });
        let emulator = Emulator {
            child: Some(child),
            link: link.to_owned(),
            status,
        };
        if rx.recv_timeout(Duration::from_secs(30)).is_err() {
            panic!(
                "the emulator did not start: {}",
                emulator.status.lock().unwrap().join("\n")
            );
        }
        emulator
    }

    /// The link's path, as a `--port` argument.
    pub fn port(&self) -> &str {
        self.link.to_str().unwrap()
    }

    /// Whether any status line so far satisfies `ok`.
    pub fn any(&self, ok: impl Fn(&str) -> bool) -> bool {
        self.status.lock().unwrap().iter().any(|l| ok(l))
    }

    /// How many status lines have come.
    /// The newest status line with a pose (`t .. s  mode ..  wheels ..  pose (..)`), once
    /// one has come.
    pub fn now(&self) -> String {
        let newest = || {
            let lines = self.status.lock().unwrap();
            lines.iter().rev().find(|l| l.contains("pose (")).cloned()
        };
        wait_until("a status line", Duration::from_secs(10), || {
            newest().is_some()
        });
        newest().unwrap()
    }

    pub fn count(&self) -> usize {
        self.status.lock().unwrap().len()
    }

    /// The latest status line, once `more` lines have come after `after` lines.
    pub fn line_after(&self, after: usize, more: usize) -> String {
        wait_until("emulator status lines", Duration::from_secs(10), || {
            self.count() > after + more
        });
        self.status.lock().unwrap().last().cloned().unwrap()
    }

    /// What the robot saw after the exit (two status lines on): wheels stopped, Passive.
    pub fn assert_stopped_and_passive(&self) {
        let last = self.line_after(self.count(), 2);
        assert!(
            last.contains("mode Passive") && last.contains("wheels 0/0"),
            "{last}"
        );
    }

    /// Waits (bounded) for a status line that contains every one of `parts`.
    pub fn wait_for_status(&self, parts: &[&str], limit: Duration) {
        let start = Instant::now();
        let seen = |s: &Vec<String>| {
            s.iter()
                .rev()
                .take(3)
                .any(|l| parts.iter().all(|p| l.contains(p)))
        };
        while start.elapsed() < limit {
            if seen(&self.status.lock().unwrap()) {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "no emulator status with {parts:?} in {limit:?}; last lines:\n{}",
            self.status
                .lock()
                .unwrap()
                .iter()
                .rev()
                .take(5)
                .cloned()
                .collect::<Vec<_>>()
                .join("\n")
        );
    }

    /// SIGTERM: the emulator's normal end, status 0.
    pub fn stop(mut self) {
        let child = self.child.take().unwrap();
        signal(&child, libc::SIGTERM);
        let (status, stderr) = finish(child, Duration::from_secs(10));
        assert!(
            status.success(),
            "the emulator after SIGTERM: {status} {stderr}"
        );
    }

    /// SIGKILL: the emulator ends without a word and leaves its link behind.
    pub fn kill9(mut self) {
        let mut child = self.child.take().unwrap();
        let _ = child.kill();
        let _ = child.wait();
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        // SAFETY: a signal to our own child, by its id.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(5) {
            if matches!(child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}

/// Three 80x60 PNGs in `dir/frames`; returns that folder.
pub fn frames(dir: &Path) -> PathBuf {
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for k in 0..3u8 {
        image::RgbImage::from_pixel(80, 60, image::Rgb([40 * k, 90, 160]))
            .save(frames.join(format!("{k:03}.png")))
            .unwrap();
    }
    frames
}

/// A folder of three 80x60 PNGs and a `vmsr run` config `dir/robot.toml` for a Create 2 on
/// `port` replaying them (relative paths: the frames are found from the config's folder),
/// with `create2` lines added to its `[create2]` section.
pub fn robot_config(dir: &Path, port: &Path, steps: u32, create2: &str) -> PathBuf {
    frames(dir);
    let text = format!(
        "backend = \"create2\"\n\
         [robot]\nradius_m = 0.17\nstep_m = 0.40\nturn_deg = 30.0\n\
         [camera]\nheight_m = 1.2\npitch_deg = -15.0\nhfov_deg = 60.0\nwidth = 80\nheight = 60\n\
         source = {{ kind = \"folder\", path = \"frames\", loop = true }}\n\
         [create2]\nport = {port:?}\n{create2}\n\
         [agent]\nmodels = {models:?}\nz = \"affordance\"\naction = \"sample\"\n\
         steps = {steps}\nseed = 0\n",
        models = root().join("models"),
    );
    let path = dir.join("robot.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The emulator on `dir/create2` with `faults`, and a config of `steps` steps for it (with
/// `create2` lines in its `[create2]` section).
pub fn emulated_robot(
    dir: &Path,
    faults: &[&str],
    steps: u32,
    create2: &str,
) -> (Emulator, PathBuf) {
    let emulator = Emulator::start(&dir.join("create2"), faults);
    let config = robot_config(dir, &emulator.link, steps, create2);
    (emulator, config)
}
