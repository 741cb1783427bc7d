//! The sensor stream parser: a byte state machine over `[19][N][id][data]...[checksum]`.
//!
//! Values are handed out only from a frame whose checksum and layout are both right, so a
//! corrupt frame can never move the odometry or fake a bumper. On any failure the parser
//! re-scans the bytes after the failed header, because every 19 is a header candidate: the
//! frame in `19 19 N ...` is found even though the first 19 was noise, and a bad length byte
//! is itself tried as a header.

use super::opcode::MAX_IDS;
use super::packet::{data_len, SensorValues};

/// The stream frame header byte.
pub const HEADER: u8 = 19;
/// The longest frame body (N) accepted when no layout is expected.
pub const MAX_BODY: usize = 255;

/// What the parser has seen, for diagnosis ("failed to receive data" needs numbers).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ParserStats {
    /// Frames accepted.
    pub frames: u64,
    /// Candidate frames whose checksum failed.
    pub bad_checksum: u64,
    /// Header candidates followed by an impossible (or unexpected) length byte.
    pub bad_length: u64,
    /// Frames with a good checksum but ids or sizes that do not match.
    pub bad_layout: u64,
    /// Bytes outside any frame (noise, ASCII text, the tail of a lost frame).
    pub skipped_bytes: u64,
}

/// One line for messages: every counter, named, so a lossy link shows as what it is.
impl std::fmt::Display for ParserStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} good frames, {} bad checksums, {} bad lengths, {} bad layouts, {} stray bytes",
            self.frames, self.bad_checksum, self.bad_length, self.bad_layout, self.skipped_bytes
        )
    }
}

impl ParserStats {
    /// Candidate frames refused for any reason.
    pub fn bad_frames(&self) -> u64 {
        self.bad_checksum + self.bad_length + self.bad_layout
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Header,
    Length,
    Body(usize),
}

/// Parses the stream into [`SensorValues`], one per valid frame.
#[derive(Clone, Debug)]
pub struct StreamParser {
    /// The ids the Stream command asked for, in order; when set, frames must match exactly.
    expected: heapless::Vec<u8, MAX_IDS>,
    expected_body: Option<usize>,
    state: State,
    /// The current candidate: header, length, body so far.
    buf: heapless::Vec<u8, { MAX_BODY + 3 }>,
    stats: ParserStats,
}

impl Default for StreamParser {
    fn default() -> Self {
        StreamParser::new()
    }
}

impl StreamParser {
    /// A parser that accepts any well-formed frame.
    pub fn new() -> StreamParser {
        StreamParser {
            expected: heapless::Vec::new(),
            expected_body: None,
            state: State::Header,
            buf: heapless::Vec::new(),
            stats: ParserStats::default(),
        }
    }

    /// A parser that accepts only frames carrying exactly `ids` in order (what our Stream
    /// command asked for): a wrong length byte is refused at once and re-tried as a header.
    /// Unknown ids or more than 64 of them give a parser that accepts any layout.
    pub fn expecting(ids: &[u8]) -> StreamParser {
        let mut p = StreamParser::new();
        let body: Option<usize> = ids.iter().map(|&id| data_len(id).map(|n| n + 1)).sum();
        if let (Some(body), Ok(v)) = (body, heapless::Vec::from_slice(ids)) {
            if (1..=MAX_BODY).contains(&body) {
                p.expected = v;
                p.expected_body = Some(body);
            }
        }
        p
    }

    pub fn stats(&self) -> ParserStats {
        self.stats
    }

    /// Forgets a half-received frame (after a reconnect), keeping the counters.
    pub fn reset(&mut self) {
        self.state = State::Header;
        self.buf.clear();
    }

    /// Feeds bytes; `on_frame` gets the values of every valid frame, in order.
    pub fn feed(&mut self, bytes: &[u8], mut on_frame: impl FnMut(&SensorValues)) {
        for &b in bytes {
            self.push(b, &mut on_frame);
        }
    }

    fn push(&mut self, byte: u8, on_frame: &mut impl FnMut(&SensorValues)) {
        // Bytes to (re)scan: the new one, then any left over by a failed candidate. A small
        // fixed stack of pending bytes keeps this allocation-free.
        let mut pending: heapless::Vec<u8, { MAX_BODY + 3 }> = heapless::Vec::new();
        let _ = pending.push(byte);
        let mut at = 0;
        while at < pending.len() {
            let b = pending[at];
            at += 1;
            match self.state {
                State::Header => {
                    if b == HEADER {
                        self.buf.clear();
                        let _ = self.buf.push(b);
                        self.state = State::Length;
                    } else {
                        self.stats.skipped_bytes += 1;
                    }
                }
                State::Length => {
                    let n = b as usize;
                    let ok = match self.expected_body {
                        Some(want) => n == want,
                        None => n >= 2,
                    };
                    if ok {
                        let _ = self.buf.push(b);
                        self.state = State::Body(n);
                    } else {
                        // The header was noise; this byte may be the real header.
                        self.stats.bad_length += 1;
                        self.stats.skipped_bytes += 1;
                        self.state = State::Header;
                        at -= 1;
                    }
                }
                State::Body(n) => {
                    let _ = self.buf.push(b);
                    if self.buf.len() < n + 3 {
                        continue;
                    }
                    self.state = State::Header;
                    match self.check() {
                        Ok(values) => {
                            self.stats.frames += 1;
                            on_frame(&values);
                        }
                        Err(bad_checksum) => {
                            if bad_checksum {
                                self.stats.bad_checksum += 1;
                            } else {
                                self.stats.bad_layout += 1;
                            }
                            self.stats.skipped_bytes += 1;
                            // Re-scan everything after the failed header, before the rest.
                            let mut rest: heapless::Vec<u8, { MAX_BODY + 3 }> =
                                heapless::Vec::new();
                            let _ = rest.extend_from_slice(&self.buf[1..]);
                            let _ = rest.extend_from_slice(&pending[at..]);
                            pending = rest;
                            at = 0;
                        }
                    }
                }
            }
        }
    }

    /// The complete candidate in `buf`: its values, or Err(true) for a bad checksum and
    /// Err(false) for a bad layout.
    fn check(&self) -> Result<SensorValues, bool> {
        let sum = self.buf.iter().fold(0u8, |s, &b| s.wrapping_add(b));
        if sum != 0 {
            return Err(true);
        }
        let body = &self.buf[2..self.buf.len() - 1];
        let mut values = SensorValues::default();
        let mut at = 0;
        let mut k = 0;
        while at < body.len() {
            let id = body[at];
            if !self.expected.is_empty() && self.expected.get(k) != Some(&id) {
                return Err(false);
            }
            let used = values.decode(id, &body[at + 1..]).ok_or(false)?;
            at += 1 + used;
            k += 1;
        }
        if !self.expected.is_empty() && k != self.expected.len() {
            return Err(false);
        }
        Ok(values)
    }
}

/// Builds one stream frame carrying `ids` from `values` (used by the emulator and tests).
/// None if an id is unknown or the frame would exceed the longest body.
pub fn encode_frame(
    ids: &[u8],
    values: &SensorValues,
) -> Option<heapless::Vec<u8, { MAX_BODY + 3 }>> {
    let mut out: heapless::Vec<u8, { MAX_BODY + 3 }> = heapless::Vec::new();
    out.extend_from_slice(&[HEADER, 0]).ok()?;
    for &id in ids {
        out.push(id).ok()?;
        if !values.encode(id, &mut out) {
            return None;
        }
    }
    let n = out.len() - 2;
    if n > MAX_BODY || out.len() == out.capacity() {
        return None;
    }
    out[1] = n as u8;
    let sum = out.iter().fold(0u8, |s, &b| s.wrapping_add(b));
    out.push(0u8.wrapping_sub(sum)).ok()?;
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(parser: &mut StreamParser, bytes: &[u8]) -> Vec<SensorValues> {
        let mut out = Vec::new();
        parser.feed(bytes, |v| out.push(*v));
        out
    }

    #[test]
    fn parses_the_spec_example() {
        // 19 5 29 2 25 13 0 163: cliff front-left signal 537 and virtual wall 0.
        let mut p = StreamParser::new();
        let got = frames(&mut p, &[19, 5, 29, 2, 25, 13, 0, 163]);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].get(29), Some(537));
        assert_eq!(got[0].get(13), Some(0));
    }

    #[test]
    fn finds_a_frame_after_a_stray_header() {
        let mut v = SensorValues::default();
        v.set(43, -5);
        v.set(44, 7);
        let frame = encode_frame(&[43, 44], &v).unwrap();
        let mut bytes = vec![19];
        for _ in 0..3 {
            bytes.extend_from_slice(&frame);
        }
        // Knowing the layout, the stray 19's "length" (19) is refused at once; without it the
        // candidate is only refused at its checksum, and the re-scan finds every frame.
        for mut p in [StreamParser::new(), StreamParser::expecting(&[43, 44])] {
            let got = frames(&mut p, &bytes);
            assert_eq!(got.len(), 3, "{:?}", p.stats());
            assert!(got.iter().all(|v| v.left_encoder() == Some(-5)));
        }
    }

    #[test]
    fn a_corrupt_frame_gives_no_values_and_the_next_one_is_found() {
        let mut v = SensorValues::default();
        v.set(7, 1);
        let good = encode_frame(&[7, 43], &v).unwrap();
        let mut bad = good.clone();
        bad[3] ^= 0x02;
        let mut bytes: Vec<u8> = b"bl-start\r\n".to_vec();
        bytes.extend_from_slice(&bad);
        bytes.extend_from_slice(&good);
        let mut p = StreamParser::expecting(&[7, 43]);
        let got = frames(&mut p, &bytes);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].bump_right(), Some(true));
        assert_eq!(p.stats().bad_checksum, 1);
    }

    #[test]
    fn a_frame_with_the_wrong_layout_is_refused() {
        let v = SensorValues::default();
        let frame = encode_frame(&[43, 44], &v).unwrap();
        let mut p = StreamParser::expecting(&[44, 43]);
        assert!(frames(&mut p, &frame).is_empty());
        assert_eq!(p.stats().bad_layout, 1);
    }
}
