//! Test doubles for the hardware seam, one set for every test (feature `mock`), in the manner
//! of embedded-hal-mock: a double is built from the transactions it expects, written out in
//! order, plays them, and panics (failing the test) on anything it was not told to expect;
//! `done()` checks that nothing expected is left.
//!
//! - [`MockCamera`]: captures that deliver a test pattern or fail with an [`ErrorKind`];
//! - [`MockBase`]: expected moves and stops, or a rule that answers any move; optionally the
//!   telemetry a robot's driver reports ([`MockBase::with_telemetry`]);
//! - [`MockLink`] / [`MockConnector`]: the serial link under the Create 2 driver: the bytes it
//!   must write, the bytes the robot sends, connects that succeed or are refused;
//! - [`ManualClock`]: time that moves only when told (or when a mock read times out), so
//!   timeouts and watchdogs are tested without sleeping.
//!
//! `MockCamera` and `MockBase` allocate nothing per call once built (the zero-allocation tick
//! test uses them); `MockLink` keeps a transcript of what was written.

use crate::action::Action;
use crate::create2::link::{Connector, Link};
use crate::hal::{self, Base, Camera, Clock, ErrorKind, ErrorType, Outcome};
use crate::pose::Pose;
use crate::telemetry::Telemetry;
use std::collections::VecDeque;
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

/// A device error of a chosen kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("mock device failed ({0:?})")]
pub struct MockError(pub ErrorKind);

impl hal::Error for MockError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// One expected capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraTx {
    /// Deliver the test pattern `v`: pixel i is `[v, i mod 256, 255 - v]`.
    Frame(u8),
    /// Fail with this kind.
    Fail(ErrorKind),
}

/// A camera that plays expected captures in order, or one capture forever.
pub struct MockCamera {
    expected: VecDeque<CameraTx>,
    forever: Option<CameraTx>,
    changing: bool,
    captures: u64,
}

impl MockCamera {
    pub fn new(expected: impl IntoIterator<Item = CameraTx>) -> MockCamera {
        MockCamera {
            expected: expected.into_iter().collect(),
            forever: None,
            changing: false,
            captures: 0,
        }
    }

    /// The same capture, as often as asked.
    pub fn repeat(tx: CameraTx) -> MockCamera {
        MockCamera {
            expected: VecDeque::new(),
            forever: Some(tx),
            changing: false,
            captures: 0,
        }
    }

    /// A different test pattern every capture (`v = 13 n mod 256`), forever.
    pub fn changing() -> MockCamera {
        MockCamera {
            expected: VecDeque::new(),
            forever: None,
            changing: true,
            captures: 0,
        }
    }

    /// Captures served so far.
    pub fn captures(&self) -> u64 {
        self.captures
    }

    /// Panics unless every expected capture was made.
    pub fn done(&self) {
        assert!(
            self.expected.is_empty(),
            "MockCamera: {} expected captures were never made: {:?}",
            self.expected.len(),
            self.expected
        );
    }
}

/// Writes test pattern `v` into `frame`.
pub fn fill_pattern(frame: &mut image::RgbImage, v: u8) {
    for (i, p) in frame.pixels_mut().enumerate() {
        p.0 = [v, (i % 256) as u8, 255 - v];
    }
}

impl ErrorType for MockCamera {
    type Error = MockError;
}

impl Camera for MockCamera {
    fn capture(&mut self, frame: &mut image::RgbImage) -> Result<(), MockError> {
        self.captures += 1;
        let tx = match (self.expected.pop_front(), self.forever) {
            (Some(tx), _) | (None, Some(tx)) => tx,
            (None, None) if self.changing => CameraTx::Frame((self.captures * 13 % 256) as u8),
            (None, None) => panic!("MockCamera: unexpected capture #{}", self.captures),
        };
        match tx {
            CameraTx::Frame(v) => {
                fill_pattern(frame, v);
                Ok(())
            }
            CameraTx::Fail(kind) => Err(MockError(kind)),
        }
    }
}

/// One expected base transaction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseTx {
    /// `execute(action)`, answered with the outcome or an error of the kind.
    Execute(Action, Result<Outcome, ErrorKind>),
    /// `stop()`.
    Stop,
}

/// How a responding base answers a move: `(action, forward moves so far including this one)`.
pub type BaseRule = fn(Action, u32) -> Result<Outcome, ErrorKind>;

/// What a base reports ([`Base::telemetry`]) after this many `execute` calls (failed ones
/// included), 0 being before the first.
pub type TelemetryRule = fn(u32) -> Telemetry;

/// A base that plays expected transactions, or answers any move by a rule. It keeps a pose
/// estimate: `Moved` goes 1 m ahead, `Turned` turns ±30°; and a transcript of what it did.
pub struct MockBase {
    expected: Option<VecDeque<BaseTx>>,
    rule: BaseRule,
    pose: Option<Pose>,
    forwards: u32,
    /// `execute` calls so far, failed ones included.
    actions: u32,
    executed: Vec<Action>,
    stops: u32,
    telemetry: Option<TelemetryRule>,
}

/// Moves the transcript holds before it would allocate.
const TRANSCRIPT: usize = 4096;

impl MockBase {
    /// A base that expects exactly these transactions, in order.
    pub fn expect(expected: impl IntoIterator<Item = BaseTx>) -> MockBase {
        MockBase {
            expected: Some(expected.into_iter().collect()),
            ..MockBase::responding(|_, _| Ok(Outcome::Stayed))
        }
    }

    /// A base that answers every move with `rule` and accepts every stop.
    pub fn responding(rule: BaseRule) -> MockBase {
        MockBase {
            expected: None,
            rule,
            pose: Some(Pose::default()),
            forwards: 0,
            actions: 0,
            executed: Vec::with_capacity(TRANSCRIPT),
            stops: 0,
            telemetry: None,
        }
    }

    /// The plain answers: moves move, turns turn, nothing collides.
    pub fn obedient() -> MockBase {
        MockBase::responding(|action, _| Ok(obedient_outcome(action)))
    }

    /// Starts from `pose` (`None`: a base without a pose estimate).
    pub fn with_pose(mut self, pose: Option<Pose>) -> MockBase {
        self.pose = pose;
        self
    }

    /// Reports telemetry as a robot's driver does: `rule(n)` after n actions (without it, the
    /// base reports nothing, as the simulator).
    pub fn with_telemetry(mut self, rule: TelemetryRule) -> MockBase {
        self.telemetry = Some(rule);
        self
    }

    /// The actions executed, in order (the first 4096: the transcript never allocates).
    pub fn executed(&self) -> &[Action] {
        &self.executed
    }

    pub fn stops(&self) -> u32 {
        self.stops
    }

    /// Panics unless every expected transaction happened.
    pub fn done(&self) {
        if let Some(left) = &self.expected {
            assert!(
                left.is_empty(),
                "MockBase: expected transactions never happened: {left:?}"
            );
        }
    }

    fn next(&mut self, what: &str) -> Option<BaseTx> {
        let expected = self.expected.as_mut()?;
        match expected.pop_front() {
            Some(tx) => Some(tx),
            None => panic!("MockBase: unexpected {what}, no transaction left"),
        }
    }
}

/// What a plain base does with `action`.
pub fn obedient_outcome(action: Action) -> Outcome {
    match action {
        Action::Stay => Outcome::Stayed,
        Action::Left | Action::Right => Outcome::Turned,
        Action::Forward => Outcome::Moved,
    }
}

impl ErrorType for MockBase {
    type Error = MockError;
}

impl Base for MockBase {
    fn execute(&mut self, action: Action) -> Result<Outcome, MockError> {
        if self.executed.len() < self.executed.capacity() {
            self.executed.push(action);
        }
        self.actions = self.actions.saturating_add(1);
        if action == Action::Forward {
            self.forwards += 1;
        }
        let answer = match self.next("execute") {
            Some(BaseTx::Execute(a, answer)) => {
                assert_eq!(
                    a, action,
                    "MockBase: expected execute({a:?}), got {action:?}"
                );
                answer
            }
            Some(BaseTx::Stop) => panic!("MockBase: expected stop(), got execute({action:?})"),
            None => (self.rule)(action, self.forwards),
        };
        let outcome = answer.map_err(MockError)?;
        if let Some(p) = self.pose.as_mut() {
            *p = match (action, outcome) {
                (Action::Forward, Outcome::Moved) => p.moved_to(p.ahead(1.0)),
                (Action::Left, Outcome::Turned) => p.turned(30f32.to_radians()),
                (Action::Right, Outcome::Turned) => p.turned(-30f32.to_radians()),
                _ => *p,
            };
        }
        Ok(outcome)
    }

    fn pose(&self) -> Option<Pose> {
        self.pose
    }

    fn stop(&mut self) -> Result<(), MockError> {
        self.stops += 1;
        match self.next("stop") {
            Some(BaseTx::Stop) | None => Ok(()),
            Some(tx) => panic!("MockBase: expected {tx:?}, got stop()"),
        }
    }

    fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry.map(|rule| rule(self.actions))
    }
}

/// Time that moves only when told: by [`ManualClock::advance`], by `sleep`, and by a
/// [`MockLink`] read that times out. Clones share one time.
#[derive(Clone, Debug, Default)]
pub struct ManualClock(Arc<AtomicU64>);

impl ManualClock {
    /// Moves time on by `d` (saturating: time never goes backwards).
    pub fn advance(&self, d: Duration) {
        let nanos = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        let _ = self
            .0
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |t| {
                Some(t.saturating_add(nanos))
            });
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.0.load(Ordering::SeqCst))
    }
    fn sleep(&self, d: Duration) {
        self.advance(d);
    }
}

/// One expected event on the serial link.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkTx {
    /// The connector opens the link.
    Open,
    /// The connector's open fails (the port is gone).
    Refuse,
    /// The driver writes exactly these bytes (over one or more writes).
    Write(Vec<u8>),
    /// The robot sends these bytes; the driver's reads get them.
    Read(Vec<u8>),
    /// The line hangs up: a read returns end of file, a write fails.
    HangUp,
}

/// The script and the transcript, shared by the connector and its links.
#[derive(Debug, Default)]
struct Script {
    expected: VecDeque<LinkTx>,
    written: Vec<u8>,
}

/// Opens [`MockLink`]s over one script and one clock.
#[derive(Clone, Debug)]
pub struct MockConnector {
    script: Arc<Mutex<Script>>,
    clock: ManualClock,
}

impl MockConnector {
    /// A connector playing `expected` (begin it with [`LinkTx::Open`]), on `clock`.
    pub fn new(expected: impl IntoIterator<Item = LinkTx>, clock: ManualClock) -> MockConnector {
        MockConnector {
            script: Arc::new(Mutex::new(Script {
                expected: expected.into_iter().collect(),
                written: Vec::new(),
            })),
            clock,
        }
    }

    /// Every byte written on any of its links.
    pub fn written(&self) -> Vec<u8> {
        self.lock().written.clone()
    }

    /// Panics unless the whole script was played.
    pub fn done(&self) {
        let s = self.lock();
        assert!(
            s.expected.is_empty(),
            "MockLink: expected transactions never happened: {:?}",
            s.expected
        );
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Script> {
        self.script.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl Connector for MockConnector {
    type Link = MockLink;

    fn connect(&mut self) -> io::Result<MockLink> {
        let mut s = self.lock();
        match s.expected.pop_front() {
            Some(LinkTx::Open) => Ok(MockLink {
                script: Arc::clone(&self.script),
                clock: self.clock.clone(),
                timeout: Duration::from_millis(20),
            }),
            Some(LinkTx::Refuse) => Err(io::Error::new(
                io::ErrorKind::NotFound,
                "mock: the port is gone",
            )),
            other => panic!("MockLink: unexpected connect, expected {other:?}"),
        }
    }

    fn name(&self) -> String {
        "mock".into()
    }
}

/// The link a [`MockConnector`] opens: plays the script's reads and checks its writes. A read
/// with nothing scripted to read next waits out its timeout on the clock and times out.
#[derive(Debug)]
pub struct MockLink {
    script: Arc<Mutex<Script>>,
    clock: ManualClock,
    timeout: Duration,
}

impl io::Read for MockLink {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let mut s = self.script.lock().unwrap_or_else(PoisonError::into_inner);
        while matches!(s.expected.front(), Some(LinkTx::Read(b)) if b.is_empty()) {
            s.expected.pop_front();
        }
        match s.expected.front_mut() {
            Some(LinkTx::Read(bytes)) => {
                let n = bytes.len().min(buf.len());
                buf[..n].copy_from_slice(&bytes[..n]);
                bytes.drain(..n);
                if bytes.is_empty() {
                    s.expected.pop_front();
                }
                Ok(n)
            }
            Some(LinkTx::HangUp) => {
                s.expected.pop_front();
                Ok(0)
            }
            _ => {
                self.clock.advance(self.timeout);
                Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "mock: nothing to read",
                ))
            }
        }
    }
}

impl io::Write for MockLink {
    /// Takes as much of `buf` as the next expected `Write` holds (one write may span several
    /// expected ones; the caller's `write_all` hands over the rest).
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        let mut s = self.script.lock().unwrap_or_else(PoisonError::into_inner);
        match s.expected.front_mut() {
            Some(LinkTx::Write(expected))
                if !buf.is_empty()
                    && buf.starts_with(&expected[..expected.len().min(buf.len())]) =>
            {
                let n = expected.len().min(buf.len());
                expected.drain(..n);
                if expected.is_empty() {
                    s.expected.pop_front();
                }
                s.written.extend_from_slice(&buf[..n]);
                Ok(n)
            }
            Some(LinkTx::HangUp) => Err(io::Error::new(
                io::ErrorKind::BrokenPipe,
                "mock: the line hung up",
            )),
            // While a test is already failing (a driver's Drop on unwind), refuse instead.
            _ if std::thread::panicking() => Err(io::Error::other("mock: unexpected write")),
            other => panic!("MockLink: unexpected write {buf:02x?}, expected {other:02x?}"),
        }
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Link for MockLink {
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()> {
        self.timeout = timeout;
        Ok(())
    }
    fn clear_input(&mut self) -> io::Result<()> {
        Ok(())
    }
}
