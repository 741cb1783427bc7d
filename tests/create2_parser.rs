//! The stream parser under random and hostile byte streams (issue 5, "Reliability"): no
//! panic, no value from a frame whose checksum failed, and every intact frame recovered, over
//! more than a million bytes per property.

use proptest::prelude::*;
use vmsr_runtime::create2::{encode_frame, SensorValues, StreamParser, STREAM_IDS};

/// A piece of a hostile stream.
#[derive(Clone, Debug)]
enum Piece {
    /// An intact frame with these encoder/bump values.
    Frame(i16, i16, u8),
    /// A frame with one byte changed.
    Corrupt(i16, i16, usize, u8),
    /// A frame cut short (bytes dropped at the end).
    Truncated(i16, i16, usize),
    /// Noise, heavy in header bytes.
    Noise(Vec<u8>),
    /// ASCII text, as a reset banner.
    Text(String),
}

fn values(left: i16, right: i16, bumps: u8) -> SensorValues {
    let mut v = SensorValues::default();
    v.set(7, (bumps & 0x0f) as i32);
    v.set(35, 2);
    v.set(43, left as i32);
    v.set(44, right as i32);
    v.set(22, 15_000);
    v
}

fn frame(left: i16, right: i16, bumps: u8) -> Vec<u8> {
    encode_frame(&STREAM_IDS, &values(left, right, bumps))
        .unwrap()
        .to_vec()
}

fn piece() -> impl Strategy<Value = Piece> {
    prop_oneof![
        4 => (any::<i16>(), any::<i16>(), any::<u8>()).prop_map(|(l, r, b)| Piece::Frame(l, r, b)),
        2 => (any::<i16>(), any::<i16>(), 0usize..35, 1u8..=255)
            .prop_map(|(l, r, at, x)| Piece::Corrupt(l, r, at, x)),
        1 => (any::<i16>(), any::<i16>(), 1usize..34).prop_map(|(l, r, n)| Piece::Truncated(l, r, n)),
        2 => prop::collection::vec(prop_oneof![Just(19u8), Just(32u8), any::<u8>()], 0..40)
            .prop_map(Piece::Noise),
        1 => "[ -~]{0,30}\r\n".prop_map(Piece::Text),
    ]
}

/// Bytes, and the frames a perfect parser must find, in order.
fn assemble(pieces: &[Piece]) -> (Vec<u8>, Vec<(i16, i16, u8)>) {
    let mut bytes = Vec::new();
    let mut want = Vec::new();
    for p in pieces {
        match p {
            Piece::Frame(l, r, b) => {
                bytes.extend(frame(*l, *r, *b));
                want.push((*l, *r, b & 0x0f));
            }
            Piece::Corrupt(l, r, at, x) => {
                let mut f = frame(*l, *r, 0);
                let at = at % f.len();
                f[at] ^= x;
                bytes.extend(f);
            }
            Piece::Truncated(l, r, n) => {
                let f = frame(*l, *r, 0);
                bytes.extend(&f[..f.len() - n]);
            }
            Piece::Noise(n) => bytes.extend(n),
            Piece::Text(t) => bytes.extend(t.as_bytes()),
        }
    }
    (bytes, want)
}

fn got(parser: &mut StreamParser, bytes: &[u8], chunk: usize) -> Vec<(i16, i16, u8)> {
    let mut out = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        parser.feed(c, |v| {
            out.push((
                v.left_encoder().unwrap(),
                v.right_encoder().unwrap(),
                v.get(7).unwrap() as u8,
            ))
        });
    }
    out
}

proptest! {
    // 256 cases of ~4.5 KB on average each: over a million bytes per property. A fixed seed
    // keeps CI reproducible; the cargo-fuzz target in fuzz/ explores without end.
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x005e_edc2),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Every intact frame is found, in order; corrupt frames, noise and text give nothing.
    /// The one thing an 8-bit checksum cannot catch: a frame cut short whose missing tail is
    /// made up by the next frame's first bytes passes 1 time in 256 (and costs that next
    /// frame). Such coincidences are counted, and must stay that rare.
    #[test]
    fn every_intact_frame_and_nothing_else(
        pieces in prop::collection::vec(piece(), 150..250),
        chunk in 1usize..200,
    ) {
        let (bytes, want) = assemble(&pieces);
        let mut parser = StreamParser::expecting(&STREAM_IDS);
        let found = got(&mut parser, &bytes, chunk);
        // Match found against want in order; what is left over are coincidences.
        let (mut w, mut extra) = (0, 0);
        for f in &found {
            if w < want.len() && *f == want[w] {
                w += 1;
            } else if w + 1 < want.len() && *f == want[w + 1] {
                // want[w] lost to a coincidence just before it.
                w += 2;
            } else {
                extra += 1;
            }
        }
        let missing = want.len() + extra - found.len();
        let truncated = pieces.iter().filter(|p| matches!(p, Piece::Truncated(..))).count();
        prop_assert!(missing <= extra, "lost {} intact frames, {} coincidences", missing, extra);
        prop_assert!(extra <= 1 + truncated / 8, "{} coincidences from {} truncated frames", extra, truncated);
        if truncated == 0 {
            prop_assert_eq!(&found, &want);
        }
    }

    /// Without truncation nothing but the intact frames comes out, exactly.
    #[test]
    fn exactly_the_intact_frames_without_truncation(
        pieces in prop::collection::vec(piece().prop_filter("no truncation", |p| !matches!(p, Piece::Truncated(..))), 150..250),
        chunk in 1usize..200,
    ) {
        let (bytes, want) = assemble(&pieces);
        let mut parser = StreamParser::expecting(&STREAM_IDS);
        prop_assert_eq!(got(&mut parser, &bytes, chunk), want);
    }

    /// Random bytes never panic the parser; a frame it accepts (rare) has a valid checksum,
    /// which we check by re-encoding it and finding it in the input.
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 4096)) {
        let mut any = StreamParser::new();
        any.feed(&bytes, |_| {});
        let mut strict = StreamParser::expecting(&STREAM_IDS);
        let mut accepted = Vec::new();
        strict.feed(&bytes, |v| accepted.push(*v));
        for v in accepted {
            let f = encode_frame(&STREAM_IDS, &v).unwrap();
            prop_assert!(bytes.windows(f.len()).any(|w| w == &f[..]));
        }
        let s = any.stats();
        prop_assert!(s.skipped_bytes <= bytes.len() as u64);
    }
}

#[test]
fn header_19_19_frame_is_recovered() {
    // docs/create2.md, "What real drivers got wrong": a frame that starts 19 19 N is lost
    // when the second 19 is not tried as a header after the bad length byte.
    let mut bytes = vec![19];
    bytes.extend(frame(100, -100, 1));
    let mut p = StreamParser::expecting(&STREAM_IDS);
    assert_eq!(got(&mut p, &bytes, 1), vec![(100, -100, 1)]);
    assert_eq!(p.stats().bad_length, 1);
}

#[test]
fn only_corrupt_frames_give_no_values() {
    let mut bytes = Vec::new();
    for k in 0..2000u32 {
        let mut f = frame(k as i16, -(k as i16), 3);
        let at = (k as usize * 7) % f.len();
        f[at] = f[at].wrapping_add(1 + (k % 250) as u8);
        bytes.extend(f);
    }
    let mut p = StreamParser::expecting(&STREAM_IDS);
    assert!(got(&mut p, &bytes, 64).is_empty());
    assert!(p.stats().bad_frames() > 0);
}
