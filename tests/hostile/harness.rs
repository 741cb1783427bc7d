//! Running `vmsr` as a child under limits, and what a clean refusal looks like.

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The address-space limit every case runs under.
pub const MEMORY_LIMIT: u64 = 4 << 30;
/// A case that takes longer than this is a hang.
pub const TIME_LIMIT: Duration = Duration::from_secs(60);

/// What a child did.
#[derive(Debug)]
pub struct Outcome {
    pub args: Vec<String>,
    /// Exit status, or `None` when it died by a signal (abort, kill).
    pub code: Option<i32>,
    pub signal: Option<i32>,
    pub stdout: String,
    pub stderr: String,
    pub elapsed: Duration,
}

/// Runs `vmsr ARGS` in `dir` under the memory and time limits.
pub fn vmsr(dir: &Path, args: &[&str]) -> Outcome {
    vmsr_with(dir, args, None)
}

/// As [`vmsr`], with bytes on standard input.
pub fn vmsr_with(dir: &Path, args: &[&str], stdin: Option<&[u8]>) -> Outcome {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_vmsr"));
    cmd.args(args)
        .current_dir(dir)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .env("RAYON_NUM_THREADS", "2")
        .env_remove("RUST_BACKTRACE");
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: MEMORY_LIMIT,
                rlim_max: MEMORY_LIMIT,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let start = Instant::now();
    let mut child = cmd.spawn().expect("start vmsr");
    if let Some(bytes) = stdin {
        let mut pipe = child.stdin.take().unwrap();
        let bytes = bytes.to_vec();
        std::thread::spawn(move || {
            use std::io::Write;
            let _ = pipe.write_all(&bytes);
        });
    }
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let out_reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
        s
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for vmsr") {
            break status;
        }
        if start.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("hang: vmsr {} ran past {TIME_LIMIT:?}", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    use std::os::unix::process::ExitStatusExt;
    Outcome {
        args: args.iter().map(|s| s.to_string()).collect(),
        code: status.code(),
        signal: status.signal(),
        stdout: String::from_utf8_lossy(&out_reader.join().unwrap()).into_owned(),
        stderr: String::from_utf8_lossy(&err_reader.join().unwrap()).into_owned(),
        elapsed: start.elapsed(),
    }
}

impl Outcome {
    /// A clean refusal: exit status 1 (2 for a command-line usage error from clap), an
    /// `error:` message containing every one of `names` (the file, key or value at fault),
    /// no panic, no abort.
    #[track_caller]
    pub fn refused(&self, names: &[&str]) -> &Self {
        self.no_crash();
        assert!(
            matches!(self.code, Some(1) | Some(2)),
            "vmsr {}: expected a refusal (exit 1 or 2), got {:?}\nstderr: {}",
            self.args.join(" "),
            self.code,
            self.stderr
        );
        assert!(
            self.stderr.contains("error:"),
            "vmsr {}: no `error:` line\nstderr: {}",
            self.args.join(" "),
            self.stderr
        );
        for name in names {
            assert!(
                self.stderr.contains(name),
                "vmsr {}: the message does not name `{name}`\nstderr: {}",
                self.args.join(" "),
                self.stderr
            );
        }
        self
    }

    /// Success, with no panic.
    #[track_caller]
    pub fn succeeded(&self) -> &Self {
        self.no_crash();
        assert_eq!(
            self.code,
            Some(0),
            "vmsr {}: expected success\nstderr: {}",
            self.args.join(" "),
            self.stderr
        );
        self
    }

    /// No panic, no death by signal, whatever the exit status.
    #[track_caller]
    pub fn no_crash(&self) -> &Self {
        assert!(
            self.signal.is_none(),
            "vmsr {}: killed by signal {:?} (abort or out of memory)\nstderr: {}",
            self.args.join(" "),
            self.signal,
            self.stderr
        );
        assert!(
            !self.stderr.contains("panicked") && self.code != Some(101),
            "vmsr {}: panicked\nstderr: {}",
            self.args.join(" "),
            self.stderr
        );
        assert!(
            !self.stderr.contains("memory allocation of"),
            "vmsr {}: allocation failure\nstderr: {}",
            self.args.join(" "),
            self.stderr
        );
        self
    }

    /// The message states a cause once: no line of the error repeats a cause already given.
    #[track_caller]
    pub fn says_each_cause_once(&self) -> &Self {
        let text = self.stderr.trim();
        for cause in text.split(": ").filter(|c| c.len() > 12) {
            assert!(
                text.matches(cause).count() == 1,
                "vmsr {}: `{cause}` is said more than once\nstderr: {}",
                self.args.join(" "),
                self.stderr
            );
        }
        self
    }
}

/// A fresh scratch folder for one case, removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("vmsr-hostile-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }
    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
    pub fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let p = self.path(name);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).unwrap();
        }
        std::fs::write(&p, bytes).unwrap();
        p
    }
    /// Every file under the folder, with its bytes: to check that nothing was destroyed,
    /// changed or left behind.
    pub fn snapshot(&self) -> Vec<(PathBuf, Vec<u8>)> {
        let mut out = Vec::new();
        let mut stack = vec![self.0.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                let meta = std::fs::symlink_metadata(&p).unwrap();
                if meta.is_dir() {
                    stack.push(p);
                } else if meta.is_file() {
                    out.push((p.clone(), std::fs::read(&p).unwrap()));
                } else {
                    out.push((p, Vec::new()));
                }
            }
        }
        out.sort();
        out
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The repository root (configs and shipped models are named from there).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
