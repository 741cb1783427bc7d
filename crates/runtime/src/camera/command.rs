//! A child process as a camera: it writes raw RGB24 frames to its stdout (e.g. `ffmpeg -f v4l2
//! -i /dev/video0 -pix_fmt rgb24 -s 80x60 -f rawvideo -`), read by a [`RawRgbSource`].
//!
//! The child's stderr is kept in a small ring so that, when it dies, the error says why
//! (exit status and the last lines it printed) instead of only "end of stream". The child
//! runs in its own process group, and the whole group is killed when the source drops, so no
//! camera process outlives a run: not even the grandchildren of a `sh -c` pipeline.

use super::{CameraError, RawRgbSource, StreamFormat};
use crate::hal::{Camera, ErrorType};
use image::RgbImage;
use std::collections::VecDeque;
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Bytes of the child's stderr kept for messages.
const STDERR_TAIL: usize = 2048;

/// How long a disconnected capture waits for the child to exit, to report its status.
const EXIT_GRACE: Duration = Duration::from_millis(500);

/// How long it then waits for the stderr reader to see the pipe close.
const STDERR_GRACE: Duration = Duration::from_millis(100);

/// A `hal::Camera` reading frames from a child process's stdout.
pub struct CommandSource {
    raw: RawRgbSource,
    child: Child,
    stderr: Arc<Mutex<VecDeque<u8>>>,
    stderr_reader: JoinHandle<()>,
}

impl CommandSource {
    /// Spawns `program args...` (no shell) writing raw RGB24 frames; see
    /// [`CommandSource::spawn_with_format`].
    pub fn spawn(
        program: &str,
        args: &[String],
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<CommandSource, CameraError> {
        CommandSource::spawn_with_format(
            program,
            args,
            StreamFormat::Rgb24,
            width,
            height,
            deadline,
        )
    }

    /// Spawns `program args...` (no shell, its own process group) with stdin closed, stdout
    /// piped and read as `format`, stderr captured.
    pub fn spawn_with_format(
        program: &str,
        args: &[String],
        format: StreamFormat,
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<CommandSource, CameraError> {
        // Check the size before starting anything that would then have to be killed.
        super::frame_len(width, height)?;
        let mut child = Command::new(program)
            .args(args)
            // Its own group (pgid = its pid): `killpg` then reaches everything it starts.
            .process_group(0)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| CameraError::Spawn {
                program: program.to_string(),
                source,
            })?;
        let stdout = child.stdout.take().expect("stdout was piped");
        let stderr_pipe = child.stderr.take().expect("stderr was piped");
        let stderr = Arc::new(Mutex::new(VecDeque::with_capacity(STDERR_TAIL)));
        let ring = Arc::clone(&stderr);
        let started = std::thread::Builder::new()
            .name(format!("camera {program} stderr"))
            .spawn(move || keep_tail(stderr_pipe, &ring));
        let raw = started
            .map_err(|source| CameraError::Spawn {
                program: program.to_string(),
                source,
            })
            .and_then(|reader| {
                let raw =
                    RawRgbSource::with_format(stdout, format, program, width, height, deadline)?;
                Ok((raw, reader))
            });
        match raw {
            Ok((raw, stderr_reader)) => Ok(CommandSource {
                raw,
                child,
                stderr,
                stderr_reader,
            }),
            Err(e) => {
                end_group(&mut child);
                Err(e)
            }
        }
    }

    /// The child's process id (for logs).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whole frames read from the child so far, counting those overtaken before a capture.
    pub fn frames_received(&self) -> u64 {
        self.raw.frames_received()
    }

    /// The last lines the child wrote to stderr, trimmed (empty if none).
    pub fn stderr_tail(&self) -> String {
        let ring = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        let (a, b) = ring.as_slices();
        let bytes = [a, b].concat();
        String::from_utf8_lossy(&bytes).trim().to_string()
    }

    /// A capture's result, a disconnection explained by the child's status and stderr.
    fn explained(&mut self, got: Result<(), CameraError>) -> Result<(), CameraError> {
        match got {
            Err(CameraError::Disconnected {
                source_name,
                frames,
                reason,
            }) => Err(CameraError::Disconnected {
                source_name,
                frames,
                reason: self.explain(reason),
            }),
            other => other,
        }
    }

    /// Adds the child's exit status and stderr tail to a disconnect reason.
    fn explain(&mut self, reason: String) -> String {
        let start = Instant::now();
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(status)) => break format!("exited with {status}"),
                Ok(None) if start.elapsed() < EXIT_GRACE => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                Ok(None) => break "still running".to_string(),
                Err(e) => break format!("status unknown: {e}"),
            }
        };
        // The last lines matter most: give the stderr reader a moment to drain the pipe.
        let start = Instant::now();
        while !self.stderr_reader.is_finished() && start.elapsed() < STDERR_GRACE {
            std::thread::sleep(Duration::from_millis(5));
        }
        let tail = self.stderr_tail();
        if tail.is_empty() {
            format!("{reason}; child {status}")
        } else {
            format!("{reason}; child {status}; stderr: {tail}")
        }
    }
}

impl ErrorType for CommandSource {
    type Error = CameraError;
}

impl Camera for CommandSource {
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), CameraError> {
        let got = self.raw.capture(frame);
        self.explained(got)
    }

    fn capture_after(
        &mut self,
        frame: &mut RgbImage,
        not_before: Instant,
    ) -> Result<(), CameraError> {
        let got = self.raw.capture_after(frame, not_before);
        self.explained(got)
    }
}

impl Drop for CommandSource {
    fn drop(&mut self) {
        end_group(&mut self.child);
    }
}

/// Kills the child's whole process group, then reaps the child. The group outlives the
/// child's exit while any member lives (a `sh -c` pipeline's grandchildren), so it is
/// signalled even when the child is gone; the kernel hands out no pid equal to the id of a
/// group that still has members, so the id cannot name someone else's group.
fn end_group(child: &mut Child) {
    if let Ok(pgid) = libc::pid_t::try_from(child.id()) {
        // SAFETY: killpg takes plain integers; an empty group only returns ESRCH.
        unsafe {
            libc::killpg(pgid, libc::SIGKILL);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// Keeps the last `STDERR_TAIL` bytes of `pipe` until it closes.
fn keep_tail(mut pipe: impl Read, ring: &Mutex<VecDeque<u8>>) {
    let mut buf = [0u8; 512];
    while let Ok(n) = pipe.read(&mut buf) {
        if n == 0 {
            return;
        }
        let mut ring = ring.lock().unwrap_or_else(|p| p.into_inner());
        for &b in &buf[..n] {
            if ring.len() == STDERR_TAIL {
                ring.pop_front();
            }
            ring.push_back(b);
        }
    }
}
