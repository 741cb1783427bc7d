//! The one-frame "latest" slot between a producer thread (a pipe reader, a V4L2 dequeue loop)
//! and the control loop.
//!
//! The loop ticks slower than a camera streams; a queue would hand it frames seconds old, so
//! each new frame replaces the one before. Three buffers rotate (the producer's, the slot's,
//! the consumer's), swapped under the lock, so nothing is allocated per frame after start.
//!
//! Every frame carries the time its first byte arrived, so a capture can refuse a frame that
//! was on its way before a given instant (the end of the last move): the robot must decide
//! on what it sees now, not on a picture taken while it was still turning.

use super::{fit_frame, frame_len, CameraError};
use image::RgbImage;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How a stream ended, as seen by its producer.
#[derive(Debug)]
pub(crate) enum End {
    /// Clean end between frames (EOF).
    Eof,
    /// The stream ended `got` bytes into a frame.
    Partial { got: usize },
    /// The bytes are not a valid stream (a y4m header or frame marker); the text says why.
    Bad(String),
    /// A read or device error; the text says which.
    Failed(String),
}

struct Slot {
    frame: Vec<u8>,
    /// Whole frames published so far; the frame in `frame` is number `seq`.
    seq: u64,
    /// When the first byte of the frame in `frame` arrived.
    stamp: Instant,
    end: Option<End>,
    /// Set when the consumer is dropped, so the producer stops at its next frame.
    closed: bool,
}

struct Shared {
    slot: Mutex<Slot>,
    ready: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        // A poisoned lock only means a thread panicked mid-swap; the slot is still usable.
        self.slot.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The producer's end: publishes whole frames, then how the stream ended.
pub(crate) struct Publisher {
    shared: Arc<Shared>,
}

impl Publisher {
    /// Swaps a filled `buf` (of the frame length) into the slot, stamped now; `buf` gets a
    /// free buffer back. False once the consumer is gone: the producer should stop.
    #[cfg_attr(not(feature = "v4l2"), allow(dead_code))]
    pub(crate) fn publish(&self, buf: &mut Vec<u8>) -> bool {
        self.publish_at(buf, Instant::now())
    }

    /// As [`Publisher::publish`], for a frame whose first byte arrived at `stamp`.
    pub(crate) fn publish_at(&self, buf: &mut Vec<u8>, stamp: Instant) -> bool {
        let mut slot = self.shared.lock();
        if slot.closed {
            return false;
        }
        std::mem::swap(&mut slot.frame, buf);
        slot.seq += 1;
        slot.stamp = stamp;
        drop(slot);
        self.shared.ready.notify_all();
        true
    }

    /// True once the consumer is gone (for producers that wake up without a frame).
    #[cfg_attr(not(feature = "v4l2"), allow(dead_code))]
    pub(crate) fn is_closed(&self) -> bool {
        self.shared.lock().closed
    }

    pub(crate) fn finish(self, end: End) {
        self.shared.lock().end.get_or_insert(end);
        self.shared.ready.notify_all();
    }
}

impl Drop for Publisher {
    /// A producer that stops without `finish` (it panicked) still ends the stream.
    fn drop(&mut self) {
        let mut slot = self.shared.lock();
        if slot.end.is_none() {
            slot.end = Some(End::Failed("frame reader stopped".into()));
        }
        drop(slot);
        self.shared.ready.notify_all();
    }
}

/// The consumer's end: `capture` takes the newest frame it has not returned yet.
pub(crate) struct Latest {
    shared: Arc<Shared>,
    spare: Vec<u8>,
    last_seq: u64,
    /// Frames skipped as too old since the last one delivered (for the error's message).
    stale: u64,
    width: u32,
    height: u32,
    deadline: Duration,
    name: String,
}

impl Latest {
    /// A slot for `width` x `height` RGB24 frames; `name` is used in messages.
    pub(crate) fn new(
        name: String,
        width: u32,
        height: u32,
        deadline: Duration,
    ) -> Result<(Latest, Publisher), CameraError> {
        let len = frame_len(width, height)?;
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                frame: vec![0; len],
                seq: 0,
                stamp: Instant::now(),
                end: None,
                closed: false,
            }),
            ready: Condvar::new(),
        });
        let publisher = Publisher {
            shared: Arc::clone(&shared),
        };
        let latest = Latest {
            shared,
            spare: vec![0; len],
            last_seq: 0,
            stale: 0,
            width,
            height,
            deadline,
            name,
        };
        Ok((latest, publisher))
    }

    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    pub(crate) fn deadline(&self) -> Duration {
        self.deadline
    }

    pub(crate) fn frame_len(&self) -> usize {
        self.spare.len()
    }

    /// Whole frames published so far, counting those overtaken before a capture.
    pub(crate) fn frames_received(&self) -> u64 {
        self.shared.lock().seq
    }

    /// Copies the newest unseen frame into `frame` (resized to the slot's size if it differs),
    /// waiting at most the deadline. Frames already published are delivered before the end.
    pub(crate) fn capture(&mut self, frame: &mut RgbImage) -> Result<(), CameraError> {
        self.capture_after(frame, None)
    }

    /// As [`Latest::capture`], but only a frame whose first byte arrived at or after
    /// `not_before`: older ones are skipped, and if no newer one comes within the deadline
    /// the error is a [`CameraError::Stale`] timeout (so too on a retry, until a frame is
    /// delivered).
    pub(crate) fn capture_after(
        &mut self,
        frame: &mut RgbImage,
        not_before: Option<Instant>,
    ) -> Result<(), CameraError> {
        let start = Instant::now();
        let mut slot = self.shared.lock();
        loop {
            if slot.seq > self.last_seq {
                if not_before.is_some_and(|t| slot.stamp < t) {
                    self.stale += slot.seq - self.last_seq;
                    self.last_seq = slot.seq;
                    continue;
                }
                std::mem::swap(&mut slot.frame, &mut self.spare);
                self.last_seq = slot.seq;
                self.stale = 0;
                break;
            }
            if let Some(end) = &slot.end {
                return Err(self.ended(end, slot.seq));
            }
            let waited = start.elapsed();
            if waited >= self.deadline {
                let deadline_ms = self.deadline.as_millis() as u64;
                return Err(if self.stale > 0 {
                    CameraError::Stale {
                        source_name: self.name.clone(),
                        deadline_ms,
                        skipped: self.stale,
                    }
                } else {
                    CameraError::Timeout {
                        source_name: self.name.clone(),
                        deadline_ms,
                        frames: slot.seq,
                    }
                });
            }
            slot = self
                .shared
                .ready
                .wait_timeout(slot, self.deadline - waited)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        drop(slot);
        fit_frame(frame, self.width, self.height);
        let dst: &mut [u8] = frame;
        dst.copy_from_slice(&self.spare);
        Ok(())
    }

    fn ended(&self, end: &End, frames: u64) -> CameraError {
        match end {
            End::Eof => CameraError::Disconnected {
                source_name: self.name.clone(),
                frames,
                reason: "end of stream".into(),
            },
            End::Partial { got } => CameraError::PartialFrame {
                source_name: self.name.clone(),
                frames,
                got: *got,
                expected: self.spare.len(),
                width: self.width,
                height: self.height,
            },
            End::Bad(why) => CameraError::BadStream {
                source_name: self.name.clone(),
                frames,
                reason: why.clone(),
            },
            End::Failed(why) => CameraError::Disconnected {
                source_name: self.name.clone(),
                frames,
                reason: why.clone(),
            },
        }
    }
}

impl Drop for Latest {
    fn drop(&mut self) {
        self.shared.lock().closed = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::{Error, ErrorKind};

    fn slot(deadline_ms: u64) -> (Latest, Publisher) {
        Latest::new("t".into(), 2, 1, Duration::from_millis(deadline_ms)).unwrap()
    }

    #[test]
    fn newest_frame_wins_and_is_returned_once() {
        let (mut latest, publisher) = slot(50);
        for v in 1..=3u8 {
            let mut buf = vec![v; 6];
            assert!(publisher.publish(&mut buf));
        }
        let mut frame = RgbImage::new(2, 1);
        latest.capture(&mut frame).unwrap();
        assert_eq!(frame.as_raw(), &vec![3; 6]);
        let e = latest.capture(&mut frame).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    }

    #[test]
    fn a_frame_from_before_the_instant_is_skipped() {
        let (mut latest, publisher) = slot(60);
        let old = Instant::now();
        std::thread::sleep(Duration::from_millis(2));
        let moved = Instant::now();
        assert!(publisher.publish_at(&mut vec![1; 6], old));
        let mut frame = RgbImage::new(2, 1);
        let e = latest.capture_after(&mut frame, Some(moved)).unwrap_err();
        assert!(matches!(e, CameraError::Stale { skipped: 1, .. }), "{e}");
        assert_eq!(e.kind(), ErrorKind::Timeout);
        assert!(publisher.publish(&mut vec![2; 6]));
        latest.capture_after(&mut frame, Some(moved)).unwrap();
        assert_eq!(frame.as_raw(), &vec![2; 6]);
    }

    #[test]
    fn dropped_producer_disconnects() {
        let (mut latest, publisher) = slot(1000);
        drop(publisher);
        let e = latest.capture(&mut RgbImage::new(2, 1)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    }

    #[test]
    fn publish_fails_after_consumer_drops() {
        let (latest, publisher) = slot(10);
        drop(latest);
        assert!(!publisher.publish(&mut vec![0; 6]));
    }
}
