//! YUV4MPEG2 (y4m), the self-describing stream `ffmpeg -f yuv4mpegpipe` writes: a stream
//! header that states the size and colour space, then `FRAME` headers that mark every frame.
//! Unlike raw RGB24, a source of the wrong size or a lost byte is detected (at the header, or
//! at the next `FRAME`) instead of read as a shifted picture.
//!
//! Every header field is honoured or refused: `W`/`H` must be the configured frame size
//! (checked before anything is allocated); `C` must be an 8-bit colour space we convert
//! (4:2:0 in any chroma siting, 4:2:2, 4:4:4, mono; absent means 420jpeg); `I`, `F` and `A`
//! do not change the bytes of a frame; the `XCOLORRANGE=FULL|LIMITED` extension picks the
//! range (default limited, BT.601, as ffmpeg's `yuv420p` is); other `X` extensions are
//! application data and ignored, as the format says.

use std::io::{ErrorKind as IoKind, Read};
use std::time::Instant;

/// The stream's first bytes.
const MAGIC: &[u8] = b"YUV4MPEG2";
/// Longest header line accepted (a real one is about 60 bytes): a stream of garbage without
/// a newline must not be read forever.
const MAX_HEADER: usize = 1024;

/// Chroma layout of an accepted colour space.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Chroma {
    /// Chroma planes at half width and half height.
    C420,
    /// Chroma planes at half width, full height.
    C422,
    /// Chroma planes at full size.
    C444,
    /// Luma only.
    Mono,
}

/// What a stream header says, once checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Header {
    pub width: u32,
    pub height: u32,
    pub chroma: Chroma,
    pub full_range: bool,
}

impl Header {
    fn chroma_size(&self) -> (usize, usize) {
        let (w, h) = (self.width as usize, self.height as usize);
        match self.chroma {
            Chroma::C420 => (w.div_ceil(2), h.div_ceil(2)),
            Chroma::C422 => (w.div_ceil(2), h),
            Chroma::C444 => (w, h),
            Chroma::Mono => (0, 0),
        }
    }

    /// Bytes of one frame's planes (after its `FRAME` line).
    pub fn frame_len(&self) -> usize {
        let (cw, ch) = self.chroma_size();
        self.width as usize * self.height as usize + 2 * cw * ch
    }

    pub fn describe(&self) -> String {
        let c = match self.chroma {
            Chroma::C420 => "4:2:0",
            Chroma::C422 => "4:2:2",
            Chroma::C444 => "4:4:4",
            Chroma::Mono => "mono",
        };
        format!("{}x{} y4m {c}", self.width, self.height)
    }
}

/// Why a stream was refused (the reader thread turns it into the stream's end).
#[derive(Debug)]
pub(crate) enum Y4mError {
    /// A clean end of stream before a frame started.
    Eof,
    /// The stream ended inside a frame's planes.
    Short { got: usize, expected: usize },
    /// A read error.
    Io(std::io::Error),
    /// The bytes are not what y4m (or the configuration) says they must be.
    Bad(String),
}

fn printable(bytes: &[u8]) -> String {
    let text: String = bytes
        .iter()
        .take(40)
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                b as char
            } else {
                '.'
            }
        })
        .collect();
    format!("{text:?}")
}

/// Reads one header line (up to and without its newline) into `line`, at most
/// [`MAX_HEADER`] bytes, and when its first byte arrived into `first`. `Ok(false)` at a
/// clean end of stream before any byte. A line that stops matching `prefix` is returned at
/// once, unfinished, for the caller to refuse: garbage is not read up to the length limit.
fn read_line(
    input: &mut impl Read,
    line: &mut Vec<u8>,
    what: &str,
    first: &mut Instant,
    prefix: &[u8],
) -> Result<bool, Y4mError> {
    line.clear();
    let mut byte = [0u8; 1];
    let mut started = false;
    loop {
        let got = input.read(&mut byte);
        if !started && matches!(got, Ok(1)) {
            started = true;
            *first = Instant::now();
        }
        match got {
            Ok(0) if line.is_empty() => return Ok(false),
            Ok(0) => {
                return Err(Y4mError::Bad(format!(
                    "the stream ended inside the {what} header {}",
                    printable(line)
                )))
            }
            Ok(_) if byte[0] == b'\n' => return Ok(true),
            Ok(_) if line.len() >= MAX_HEADER => {
                return Err(Y4mError::Bad(format!(
                    "the {what} header is longer than {MAX_HEADER} bytes: {}",
                    printable(line)
                )))
            }
            Ok(_) => {
                line.push(byte[0]);
                if line.len() <= prefix.len() && !prefix.starts_with(line) {
                    return Ok(true);
                }
            }
            Err(e) if e.kind() == IoKind::Interrupted => {}
            Err(e) => return Err(Y4mError::Io(e)),
        }
    }
}

/// A decimal size field (`W`, `H`): digits only, 1..=8192 (the camera's own bound).
fn size_field(name: char, text: &str) -> Result<u32, Y4mError> {
    let ok = !text.is_empty() && text.len() <= 5 && text.bytes().all(|b| b.is_ascii_digit());
    match text.parse::<u32>() {
        Ok(v) if ok && (1..=8192).contains(&v) => Ok(v),
        _ => Err(Y4mError::Bad(format!(
            "stream header field {name}{text:?} is not a size in 1..=8192"
        ))),
    }
}

/// A `n:d` ratio field (`F`, `A`): checked for form, not used.
fn ratio_field(name: char, text: &str) -> Result<(), Y4mError> {
    let ok = text.split_once(':').is_some_and(|(n, d)| {
        [n, d]
            .iter()
            .all(|p| !p.is_empty() && p.len() <= 10 && p.bytes().all(|b| b.is_ascii_digit()))
    });
    if ok {
        Ok(())
    } else {
        Err(Y4mError::Bad(format!(
            "stream header field {name}{text:?} is not a ratio n:d"
        )))
    }
}

/// Parses a stream header line (without its newline).
pub(crate) fn parse_header(line: &[u8]) -> Result<Header, Y4mError> {
    let rest = line.strip_prefix(MAGIC).ok_or_else(|| {
        Y4mError::Bad(format!(
            "not a YUV4MPEG2 stream: it starts {} (expected \"YUV4MPEG2 \"; \
             `ffmpeg ... -f yuv4mpegpipe -` writes one)",
            printable(line)
        ))
    })?;
    let text = std::str::from_utf8(rest)
        .map_err(|_| Y4mError::Bad("the stream header is not ASCII text".into()))?;
    let (mut width, mut height) = (None, None);
    let mut chroma = Chroma::C420;
    let mut full_range = false;
    for field in text.split(' ').filter(|f| !f.is_empty()) {
        let mut chars = field.chars();
        let tag = chars.next().unwrap_or(' ');
        let value = chars.as_str();
        match tag {
            'W' => width = Some(size_field('W', value)?),
            'H' => height = Some(size_field('H', value)?),
            'F' | 'A' => ratio_field(tag, value)?,
            'I' => {
                if !matches!(value, "p" | "t" | "b" | "m" | "?") {
                    return Err(Y4mError::Bad(format!(
                        "stream header field I{value:?} is not an interlacing (p, t, b, m)"
                    )));
                }
            }
            'C' => {
                chroma = match value {
                    "420jpeg" | "420paldv" | "420mpeg2" | "420" => Chroma::C420,
                    "422" => Chroma::C422,
                    "444" => Chroma::C444,
                    "mono" => Chroma::Mono,
                    other => {
                        return Err(Y4mError::Bad(format!(
                            "colour space C{other} is not supported (8-bit 420jpeg, 420paldv, \
                             420mpeg2, 420, 422, 444 or mono; `ffmpeg -pix_fmt yuv420p` writes 420jpeg)"
                        )))
                    }
                }
            }
            'X' => match value.strip_prefix("COLORRANGE=") {
                Some("FULL") => full_range = true,
                Some("LIMITED") => full_range = false,
                Some(other) => {
                    return Err(Y4mError::Bad(format!(
                        "stream header XCOLORRANGE={other} is not FULL or LIMITED"
                    )))
                }
                None => {}
            },
            _ => {
                return Err(Y4mError::Bad(format!(
                    "stream header field {:?} is not a YUV4MPEG2 field (W, H, F, I, A, C, X)",
                    field
                )))
            }
        }
    }
    match (width, height) {
        (Some(width), Some(height)) => Ok(Header {
            width,
            height,
            chroma,
            full_range,
        }),
        _ => Err(Y4mError::Bad(
            "the stream header has no W (width) or no H (height)".into(),
        )),
    }
}

/// Reads the stream header and checks it against the configured size.
pub(crate) fn read_stream_header(
    input: &mut impl Read,
    width: u32,
    height: u32,
) -> Result<Header, Y4mError> {
    let mut line = Vec::with_capacity(128);
    if !read_line(input, &mut line, "stream", &mut Instant::now(), MAGIC)? {
        return Err(Y4mError::Eof);
    }
    let header = parse_header(&line)?;
    if (header.width, header.height) != (width, height) {
        return Err(Y4mError::Bad(format!(
            "the stream is {}x{} but [camera] width/height say {width}x{height} \
             (scale it in the source, e.g. ffmpeg -s {width}x{height})",
            header.width, header.height
        )));
    }
    Ok(header)
}

/// Reads one frame (its `FRAME` line and planes) into `planes` (of `header.frame_len()`
/// bytes) and returns when its first byte arrived; `line` is scratch. `Eof` only at a clean
/// end between frames; `frame` numbers it in messages.
pub(crate) fn read_frame(
    input: &mut impl Read,
    header: &Header,
    line: &mut Vec<u8>,
    planes: &mut [u8],
    frame: u64,
) -> Result<Instant, Y4mError> {
    let mut stamp = Instant::now();
    if !read_line(input, line, "FRAME", &mut stamp, b"FRAME")? {
        return Err(Y4mError::Eof);
    }
    // "FRAME" alone or followed by parameters; anything else means the bytes before were
    // not the size the header promised.
    if line.as_slice() != b"FRAME" && !line.starts_with(b"FRAME ") {
        return Err(Y4mError::Bad(format!(
            "frame {frame}: expected a FRAME header, found {} (the frames are not {} bytes: \
             a wrong size or lost bytes)",
            printable(line),
            header.frame_len()
        )));
    }
    let mut filled = 0;
    while filled < planes.len() {
        match input.read(&mut planes[filled..]) {
            Ok(0) => {
                return Err(Y4mError::Short {
                    got: filled,
                    expected: planes.len(),
                })
            }
            Ok(n) => filled += n,
            Err(e) if e.kind() == IoKind::Interrupted => {}
            Err(e) => return Err(Y4mError::Io(e)),
        }
    }
    Ok(stamp)
}

/// Converts one frame's planes to RGB24 (`rgb` of width * height * 3 bytes), BT.601.
pub(crate) fn to_rgb(header: &Header, planes: &[u8], rgb: &mut [u8]) {
    let (w, h) = (header.width as usize, header.height as usize);
    let (cw, ch) = header.chroma_size();
    let (luma, chroma) = planes.split_at(w * h);
    let (cb, cr) = chroma.split_at(cw * ch);
    for y in 0..h {
        for x in 0..w {
            let yy = f32::from(luma[y * w + x]);
            let (u, v) = match header.chroma {
                Chroma::Mono => (128.0, 128.0),
                c => {
                    let (cx, cy) = match c {
                        Chroma::C420 => (x / 2, y / 2),
                        Chroma::C422 => (x / 2, y),
                        _ => (x, y),
                    };
                    let k = cy * cw + cx;
                    (f32::from(cb[k]), f32::from(cr[k]))
                }
            };
            let (yy, u, v) = if header.full_range {
                (yy, u - 128.0, v - 128.0)
            } else {
                (
                    (yy - 16.0) * (255.0 / 219.0),
                    (u - 128.0) * (255.0 / 224.0),
                    (v - 128.0) * (255.0 / 224.0),
                )
            };
            let px = &mut rgb[(y * w + x) * 3..][..3];
            px[0] = (yy + 1.402 * v).round().clamp(0.0, 255.0) as u8;
            px[1] = (yy - 0.344_136 * u - 0.714_136 * v)
                .round()
                .clamp(0.0, 255.0) as u8;
            px[2] = (yy + 1.772 * u).round().clamp(0.0, 255.0) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_fields_are_honoured_or_refused() {
        let h = parse_header(b"YUV4MPEG2 W4 H2 F25:1 Ip A1:1 C444 XYSCSS=444").unwrap();
        assert_eq!((h.width, h.height, h.chroma), (4, 2, Chroma::C444));
        assert_eq!(h.frame_len(), 24);
        let h = parse_header(b"YUV4MPEG2 W5 H3").unwrap();
        assert_eq!(h.chroma, Chroma::C420);
        assert_eq!(h.frame_len(), 15 + 2 * 3 * 2);
        for bad in [
            &b"YUV4MPEG2 W4 H2 C420p10"[..],
            b"YUV4MPEG2 W0 H2",
            b"YUV4MPEG2 W100000 H100000",
            b"YUV4MPEG2 W4",
            b"YUV4MPEG2 W4 H2 Z1",
            b"YUV4MPEG2 W4 H2 XCOLORRANGE=ODD",
            b"P6 4 2 255",
        ] {
            assert!(
                matches!(parse_header(bad), Err(Y4mError::Bad(_))),
                "{}",
                String::from_utf8_lossy(bad)
            );
        }
    }

    #[test]
    fn grey_converts_to_grey_and_full_range_white_to_white() {
        let h = parse_header(b"YUV4MPEG2 W2 H2 C420jpeg").unwrap();
        let planes = [126, 126, 126, 126, 128, 128];
        let mut rgb = [0u8; 12];
        to_rgb(&h, &planes, &mut rgb);
        assert!(rgb.iter().all(|&b| b == 128), "{rgb:?}");
        let h = parse_header(b"YUV4MPEG2 W2 H1 C444 XCOLORRANGE=FULL").unwrap();
        let mut rgb = [0u8; 6];
        to_rgb(&h, &[255, 255, 128, 128, 128, 128], &mut rgb);
        assert_eq!(rgb, [255; 6]);
    }
}
