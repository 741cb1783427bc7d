//! Videos in (mp4, mov, mkv, webm), through ffmpeg as a child process: a phone's or a
//! camera's recording, cropped about its centre to the field of view and aspect ratio the
//! models were trained on, then scaled to the models' size, never stretched; frames picked
//! by rate (`fps`) or by count (`every`), so that one frame follows the last by about one
//! robot step. `ffprobe` reads the size, `ffmpeg` decodes (`-vf fps,crop,scale`, raw RGB on
//! its standard output). Videos out too (`vmsr sim video`): raw RGB into ffmpeg, H.264 or VP9.

use anyhow::{bail, Context};
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

/// File extensions read as videos.
pub const EXTENSIONS: [&str; 4] = ["mp4", "mov", "mkv", "webm"];

/// Most frames kept from one video (80x60: about 1.4 GB in memory).
pub const MAX_FRAMES: usize = 100_000;

/// Whether `path` names a video by its extension.
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// How frames are picked.
#[derive(Clone, Copy, Debug)]
pub enum Pick {
    /// This many a second of video.
    Fps(f64),
    /// Every n-th decoded frame (the first included).
    Every(u32),
}

/// The crop, in the video's pixels, about the centre, at the models' aspect `(w, h)`, that
/// shows `trained_hfov` degrees across of a video `(vw, vh)` of `video_hfov` degrees, and the
/// degrees it really shows across: fewer where the video is too narrow, or (a 16:9 phone
/// video) too short for the trained view at that aspect; then the crop is as large as the
/// video allows, never stretched.
pub fn centre_crop(
    (vw, vh): (u32, u32),
    video_hfov: f64,
    trained_hfov: f64,
    (w, h): (u32, u32),
) -> (u32, u32, f64) {
    let half = |deg: f64| (deg.to_radians() / 2.0).tan();
    let aspect = f64::from(h) / f64::from(w);
    let mut cw = f64::from(vw) * (half(trained_hfov) / half(video_hfov)).min(1.0);
    if cw * aspect > f64::from(vh) {
        cw = f64::from(vh) / aspect;
    }
    // Even sizes: some pixel formats need them.
    let even = |v: f64| ((v / 2.0).floor() as u32 * 2).max(2);
    let (cw, ch) = (even(cw), even(cw * aspect));
    let shown = 2.0
        * (half(video_hfov) * f64::from(cw) / f64::from(vw))
            .atan()
            .to_degrees();
    (cw, ch, shown)
}

/// A video's frames, picked, cropped and scaled: `count` frames of `width` x `height` RGB.
pub struct Frames {
    pub data: Vec<u8>,
    pub count: usize,
    pub width: u32,
    pub height: u32,
    /// The video's own size, the crop taken from it and the degrees the crop shows across.
    pub source: (u32, u32),
    pub crop: (u32, u32),
    pub shown_hfov: f64,
}

/// A child's spawn error, saying what to install where the program is missing.
fn spawn_error(program: &str, e: std::io::Error) -> anyhow::Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        anyhow::anyhow!(
            "{program} is not installed (Debian and Ubuntu: `apt install ffmpeg`): videos are \
             read through it"
        )
    } else {
        anyhow::anyhow!("cannot start {program}: {e}")
    }
}

/// What ffmpeg says on its standard error, read by a thread of its own so that a chatty child
/// never blocks on a full pipe; joined for the message of a failure.
fn collect_stderr(
    child: &mut std::process::Child,
) -> anyhow::Result<std::thread::JoinHandle<String>> {
    let mut stderr = child.stderr.take().context("ffmpeg's standard error")?;
    Ok(std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    }))
}

/// The first video stream's size, by ffprobe.
fn probe(path: &Path) -> anyhow::Result<(u32, u32)> {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .args(["stream=width,height", "-of", "csv=p=0:s=x"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_error("ffprobe", e))?;
    let says = String::from_utf8_lossy(&out.stderr).trim().to_string();
    if !out.status.success() {
        bail!("{}: not a video ffprobe reads: {says}", path.display());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let size = text.lines().next().unwrap_or("").trim();
    let parsed = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .filter(|&(w, h)| (1..=16_384).contains(&w) && (1..=16_384).contains(&h));
    parsed.with_context(|| format!("{}: no video stream ({size:?} {says})", path.display()))
}

/// Decodes `path` into frames of `size` (the models' input), `pick`ed, cropped to
/// `trained_hfov` from the video's `video_hfov`.
pub fn decode(
    path: &Path,
    pick: Pick,
    video_hfov: f64,
    trained_hfov: f64,
    size: (u32, u32),
) -> anyhow::Result<Frames> {
    // Read as a file first: a FIFO or a device named `x.mp4` is refused by name.
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a regular file", path.display());
    }
    let source = probe(path)?;
    let (cw, ch, shown_hfov) = centre_crop(source, video_hfov, trained_hfov, size);
    let crop = (cw, ch);
    let (w, h) = size;
    let mut filters = Vec::new();
    if let Pick::Fps(fps) = pick {
        // The frame on screen at each pick time k/fps (rounding up maps the frames up to that
        // time onto pick k, and the last of them is kept; ffmpeg's default, rounding to the
        // nearest, keeps the frame half a pick later), and the last frame too when the video
        // ends on a pick.
        filters.push(format!("fps={fps}:round=up:eof_action=pass"));
    }
    filters.push(format!(
        "crop={}:{}:(iw-{})/2:(ih-{})/2",
        crop.0, crop.1, crop.0, crop.1
    ));
    filters.push(format!("scale={w}:{h}:flags=area"));
    let mut child = Command::new("ffmpeg")
        .args(["-nostdin", "-v", "error", "-i"])
        .arg(path)
        .args([
            "-an",
            "-vf",
            &filters.join(","),
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| spawn_error("ffmpeg", e))?;
    let errors = collect_stderr(&mut child)?;
    let frame_len = 3 * w as usize * h as usize;
    let mut stdout = child.stdout.take().context("ffmpeg's standard output")?;
    let mut data = Vec::new();
    let mut frame = vec![0u8; frame_len];
    let (mut decoded, mut count) = (0u64, 0usize);
    let result = loop {
        match read_frame(&mut stdout, &mut frame) {
            Ok(false) => break Ok(()),
            Ok(true) => {}
            Err(e) => break Err(e),
        }
        let keep = match pick {
            Pick::Fps(_) => true,
            Pick::Every(n) => decoded % u64::from(n) == 0,
        };
        decoded += 1;
        if keep {
            if count == MAX_FRAMES {
                break Err(anyhow::anyhow!(
                    "more than {MAX_FRAMES} frames picked: cut the video, or pick fewer \
                     (--fps, --every)"
                ));
            }
            data.extend_from_slice(&frame);
            count += 1;
        }
    };
    if result.is_err() {
        let _ = child.kill();
    }
    let status = child.wait().context("waiting for ffmpeg")?;
    let says = errors.join().unwrap_or_default();
    result.with_context(|| format!("{}", path.display()))?;
    if !status.success() {
        bail!(
            "{}: ffmpeg failed ({status}): {}",
            path.display(),
            says.trim()
        );
    }
    Ok(Frames {
        data,
        count,
        width: w,
        height: h,
        source,
        crop,
        shown_hfov,
    })
}

/// The muxer and encoder ffmpeg writes a video file with, by its extension: H.264 in
/// mp4, mov and mkv (what phones record), VP9 in webm.
fn muxer(path: &Path) -> anyhow::Result<(&'static str, &'static [&'static str])> {
    const H264: &[&str] = &["-c:v", "libx264", "-preset", "veryfast", "-crf", "18"];
    const VP9: &[&str] = &[
        "-c:v",
        "libvpx-vp9",
        "-deadline",
        "realtime",
        "-cpu-used",
        "8",
    ];
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    Ok(match ext.as_deref() {
        Some("mp4") => ("mp4", H264),
        Some("mov") => ("mov", H264),
        Some("mkv") => ("matroska", H264),
        Some("webm") => ("webm", VP9),
        _ => bail!(
            "{}: expected a video file name ending in {}",
            path.display(),
            EXTENSIONS.join(", ")
        ),
    })
}

/// A video being written by ffmpeg from raw RGB frames on its standard input, under a
/// temporary name beside the destination: [`Encoder::finish`] renames it into place once
/// ffmpeg has written the whole file, and dropping an unfinished encoder removes it.
pub struct Encoder {
    child: std::process::Child,
    stdin: Option<std::process::ChildStdin>,
    errors: Option<std::thread::JoinHandle<String>>,
    temp: std::path::PathBuf,
    dest: std::path::PathBuf,
    frame_len: usize,
    frames: u64,
}

impl Encoder {
    /// Starts ffmpeg on `dest` (its extension picks the format) for `width` x `height`
    /// frames at `fps` (even sizes: the 4:2:0 pixel format players expect needs them).
    pub fn create(dest: &Path, width: u32, height: u32, fps: u32) -> anyhow::Result<Encoder> {
        let (format, codec) = muxer(dest)?;
        if !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            bail!("{width}x{height}: a video's width and height must be even");
        }
        let temp = super::output::temp_beside(dest)?;
        let mut child = Command::new("ffmpeg")
            .args(["-nostdin", "-v", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", "rgb24", "-s", &format!("{width}x{height}")])
            .args(["-r", &fps.to_string(), "-i", "-", "-an"])
            .args(codec)
            .args(["-pix_fmt", "yuv420p", "-f", format])
            .arg(&temp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_error("ffmpeg", e))?;
        let errors = collect_stderr(&mut child)?;
        Ok(Encoder {
            stdin: child.stdin.take(),
            child,
            errors: Some(errors),
            temp,
            dest: dest.to_owned(),
            frame_len: 3 * width as usize * height as usize,
            frames: 0,
        })
    }

    /// Appends one row-major RGB frame.
    pub fn push(&mut self, rgb: &[u8]) -> anyhow::Result<()> {
        use std::io::Write;
        if rgb.len() != self.frame_len {
            bail!(
                "a frame of {} bytes, expected {}",
                rgb.len(),
                self.frame_len
            );
        }
        let stdin = self
            .stdin
            .as_mut()
            .context("ffmpeg's standard input is closed")?;
        if let Err(e) = stdin.write_all(rgb) {
            let says = self.stop();
            bail!("ffmpeg stopped reading frames ({e}): {}", says.trim());
        }
        self.frames += 1;
        Ok(())
    }

    /// Ends the stream, waits for ffmpeg and moves the video into place; the frame count.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        drop(self.stdin.take());
        let status = self.child.wait().context("waiting for ffmpeg")?;
        let says = self.errors.take().map(|e| e.join().unwrap_or_default());
        if !status.success() {
            bail!(
                "{}: ffmpeg failed ({status}): {}",
                self.dest.display(),
                says.unwrap_or_default().trim()
            );
        }
        super::output::commit(&self.temp, &self.dest)?;
        Ok(self.frames)
    }

    /// Stops ffmpeg and returns what it said.
    fn stop(&mut self) -> String {
        drop(self.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.errors
            .take()
            .map(|e| e.join().unwrap_or_default())
            .unwrap_or_default()
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        if self.errors.is_some() {
            self.stop();
        }
        // Finished: renamed away already; otherwise half a video.
        let _ = std::fs::remove_file(&self.temp);
    }
}

/// One whole frame into `buf`; `false` at a clean end of the stream.
fn read_frame(r: &mut impl Read, buf: &mut [u8]) -> anyhow::Result<bool> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) if got == 0 => return Ok(false),
            Ok(0) => bail!(
                "ffmpeg's output ended inside a frame ({got} of {} bytes)",
                buf.len()
            ),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e).context("reading ffmpeg's output"),
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crop_keeps_the_aspect_and_as_much_of_the_trained_view_as_the_video_has() {
        // 4:3 at 70°: 60° across, whole height to spare.
        let (cw, ch, shown) = centre_crop((1440, 1080), 70.0, 60.0, (80, 60));
        let want = 1440.0 * (30f64.to_radians().tan() / 35f64.to_radians().tan());
        assert!((f64::from(cw) - want).abs() <= 2.0, "{cw} vs {want}");
        assert!((f64::from(ch) / f64::from(cw) - 0.75).abs() < 0.01);
        assert!((shown - 60.0).abs() < 0.2, "{shown}");
        // The same field of view: the whole frame.
        let (cw, ch, shown) = centre_crop((640, 480), 60.0, 60.0, (80, 60));
        assert_eq!((cw, ch), (640, 480));
        assert!((shown - 60.0).abs() < 1e-9);
        // A 16:9 phone video at 70°: too short for 60° at 4:3, so its whole height, and
        // fewer degrees across.
        let (cw, ch, shown) = centre_crop((1920, 1080), 70.0, 60.0, (80, 60));
        assert_eq!((cw, ch), (1440, 1080));
        assert!(shown < 60.0 && shown > 50.0, "{shown}");
        // A narrower video than trained: all of it, and fewer degrees.
        let (cw, _, shown) = centre_crop((640, 480), 50.0, 60.0, (80, 60));
        assert_eq!(cw, 640);
        assert!((shown - 50.0).abs() < 1e-9);
    }
}
