//! The Create 2 driver: Start, Safe, a sensor stream, Drive Direct, and the four discrete
//! actions executed closed-loop on encoder odometry.
//!
//! Synchronous by design: the driver reads the stream only while it acts, and drains what
//! queued up in between, so there is no thread to share state with. Safety rules (from
//! docs/create2.md, "Modes"): a bump, cliff or wheel drop stops the wheels and backs off;
//! a cliff on [`CLIFF_LIMIT`] actions in a row stops the wheels and ends with an error;
//! no valid frame for `frame_timeout` stops the wheels and reconnects; a drop to Passive
//! re-enters Safe; dropping the driver leaves the robot stopped and in Passive.

use super::error::{DriverError, StatsLine};
use super::link::{Connector, Link};
use super::motion;
use super::odometry::{Geometry, Odometry};
use super::opcode::Command;
use super::packet::{OiMode, SensorValues};
use super::parser::{ParserStats, StreamParser};
use crate::action::Action;
use crate::hal::{Base, Clock, ErrorType, Outcome, SystemClock};
use crate::pose::Pose;
use crate::telemetry::{BaseEvent, Battery, EventCounts, Telemetry};
use std::io::{ErrorKind as IoKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The packets the driver streams: bumps and drops, cliffs, buttons, charging state, voltage,
/// current, charge, capacity, OI mode, encoders. 20 data bytes + 14 ids + 3 = 37 bytes a
/// frame, far under the 172 a 15 ms frame allows at 115200 baud.
pub const STREAM_IDS: [u8; 14] = [7, 9, 10, 11, 12, 18, 21, 22, 23, 25, 26, 35, 43, 44];

/// Actions in a row that may end on a cliff before the driver stops for good. A cliff makes
/// every move a short back-off, and a robot that keeps sensing one (a stair edge all around,
/// a dirty or failed sensor) would otherwise reverse blind for the whole run.
pub const CLIFF_LIMIT: u32 = 3;

/// A move ends once it is this close to its target (wheel travel, mm): a little under one
/// 15 ms frame at the ramps' end speed (40 mm/s: 0.6 mm), so it stops within a frame of the
/// mark instead of a fixed margin short of it (2 mm made every 30 degree turn 1 degree short).
pub const END_TOLERANCE_MM: f64 = 0.5;

/// How long, after a press of the Clean button, the driver waits for its release before the
/// robot may be left in Passive (see `Create2::await_release`).
pub const BUTTON_RELEASE_WAIT: Duration = Duration::from_secs(3);

/// The only baud rate the driver streams at: a 15 ms period at 115200 8N1 carries 172 bytes,
/// at 19200 only 28, fewer than the 37-byte frame of [`STREAM_IDS`].
pub const STREAM_BAUD: u32 = 115_200;

/// How the driver moves and when it gives up (from `[create2]` in the config).
#[derive(Clone, Debug)]
pub struct DriverSettings {
    /// One forward step, mm.
    pub step_mm: f64,
    /// One turn, radians.
    pub turn_rad: f64,
    /// Cruise wheel speed of forward steps, mm/s.
    pub speed_mm_s: f64,
    /// Cruise wheel speed of turns, mm/s.
    pub turn_speed_mm_s: f64,
    /// Speed at the start and end of every move, mm/s.
    pub min_speed_mm_s: f64,
    /// Acceleration and deceleration, mm/s².
    pub accel_mm_s2: f64,
    /// Distance backed off after a bump or cliff, mm.
    pub backoff_mm: f64,
    /// No valid frame for this long stops the wheels and starts a recovery.
    pub frame_timeout: Duration,
    /// How long the robot has to answer after Start / Safe / Stream.
    pub connect_timeout: Duration,
    /// Reconnect attempts after a hang-up or silence, with doubling backoff from `backoff`.
    pub reconnect_attempts: u32,
    pub reconnect_backoff: Duration,
    /// A move taking longer than this is stopped and reported (wheels stuck).
    pub action_timeout: Duration,
    pub geometry: Geometry,
}

impl Default for DriverSettings {
    fn default() -> Self {
        DriverSettings {
            step_mm: 400.0,
            turn_rad: 30f64.to_radians(),
            speed_mm_s: 250.0,
            turn_speed_mm_s: 150.0,
            min_speed_mm_s: 40.0,
            accel_mm_s2: 500.0,
            backoff_mm: 50.0,
            frame_timeout: Duration::from_millis(100),
            connect_timeout: Duration::from_secs(1),
            reconnect_attempts: 5,
            reconnect_backoff: Duration::from_millis(100),
            action_timeout: Duration::from_secs(10),
            geometry: Geometry::default(),
        }
    }
}

/// Counters for diagnosis and the soak benchmark.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct DriverStats {
    pub parser: ParserStats,
    /// Times the wheels were stopped because frames stopped coming.
    pub watchdog_stops: u64,
    /// Watchdog stops after which frames came back on the same link (no reconnect needed).
    pub stalls_recovered: u64,
    pub reconnects: u64,
    /// Times a drop to Passive was answered with Safe.
    pub safe_reentries: u64,
    pub bumps: u64,
    pub cliffs: u64,
    /// Encoder samples dropped as glitches (a damaged frame that passed its checksum).
    pub odometry_glitches: u64,
}

/// Safety events seen in the frames since the current move began.
#[derive(Clone, Copy, Debug, Default)]
struct Events {
    bump: bool,
    cliff: bool,
    wheel_drop: bool,
    passive: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Move {
    Forward(f64),
    Back(f64),
    Turn(f64),
}

impl Move {
    fn name(self) -> &'static str {
        match self {
            Move::Forward(_) => "forward step",
            Move::Back(_) => "back-off",
            Move::Turn(_) => "turn",
        }
    }
}

/// A Create 2 on a link.
pub struct Create2<C: Connector, K: Clock = SystemClock> {
    connector: C,
    clock: K,
    port: String,
    link: Option<C::Link>,
    parser: StreamParser,
    odometry: Odometry,
    latest: SensorValues,
    /// Clock time of the last valid frame.
    last_frame: Duration,
    /// Some firmware reports the OI mode one too high; measured after Start (Passive).
    mode_offset: i32,
    settings: DriverSettings,
    stats: DriverStats,
    events: Events,
    /// Actions in a row that ended on a cliff (see [`CLIFF_LIMIT`]).
    cliff_ticks: u32,
    interrupt: Arc<AtomicBool>,
    /// The Clean button was seen pressed: every move from then on is refused (the robot's
    /// own stop button, for whoever stands beside it). Never cleared: a new driver starts
    /// afresh.
    stop_pressed: bool,
    buf: [u8; 1024],
}

impl<C: Connector> Create2<C> {
    /// Opens the link, sends Start, streams the driver's packets and enters Safe mode.
    /// Odometry starts at `start` (the world pose, where known; else the origin).
    pub fn connect(
        connector: C,
        settings: DriverSettings,
        start: Pose,
    ) -> Result<Create2<C>, DriverError> {
        Create2::connect_with_clock(connector, settings, start, SystemClock::default())
    }

    /// Like [`Create2::connect`] but stays in Passive: sensors only, the wheels never move
    /// (`vmsr create2 probe`).
    pub fn connect_passive(
        connector: C,
        settings: DriverSettings,
    ) -> Result<Create2<C>, DriverError> {
        let mut driver =
            Create2::open(connector, settings, Pose::default(), SystemClock::default())?;
        driver.handshake(false)?;
        Ok(driver)
    }
}

impl<C: Connector, K: Clock> Create2<C, K> {
    /// [`Create2::connect`] on the given clock: every timeout, watchdog, backoff and pause of
    /// the driver is measured on it.
    pub fn connect_with_clock(
        connector: C,
        settings: DriverSettings,
        start: Pose,
        clock: K,
    ) -> Result<Create2<C, K>, DriverError> {
        let mut driver = Create2::open(connector, settings, start, clock)?;
        driver.handshake(true)?;
        Ok(driver)
    }

    fn open(
        mut connector: C,
        settings: DriverSettings,
        start: Pose,
        clock: K,
    ) -> Result<Create2<C, K>, DriverError> {
        let port = connector.name();
        let link = connector.connect().map_err(|source| DriverError::Open {
            port: port.clone(),
            source,
        })?;
        Ok(Create2 {
            connector,
            port,
            link: Some(link),
            parser: StreamParser::expecting(&STREAM_IDS),
            odometry: Odometry::new(settings.geometry, start),
            latest: SensorValues::default(),
            last_frame: clock.now(),
            clock,
            mode_offset: 0,
            settings,
            stats: DriverStats::default(),
            events: Events::default(),
            cliff_ticks: 0,
            interrupt: Arc::new(AtomicBool::new(false)),
            stop_pressed: false,
            buf: [0; 1024],
        })
    }

    /// Set it (from a Ctrl-C handler) to make the current move stop and return
    /// [`DriverError::Interrupted`].
    pub fn interrupt_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.interrupt)
    }

    pub fn stats(&self) -> DriverStats {
        DriverStats {
            parser: self.parser.stats(),
            odometry_glitches: self.odometry.glitches(),
            ..self.stats
        }
    }

    /// Whether the robot's Clean button has been pressed since the driver connected (every
    /// move since is refused with [`DriverError::StopButton`]).
    pub fn stop_pressed(&self) -> bool {
        self.stop_pressed
    }

    /// The newest value of every streamed packet.
    pub fn sensors(&self) -> &SensorValues {
        &self.latest
    }

    /// The newest battery reading (charge, capacity, voltage), once a frame has brought one.
    pub fn battery(&self) -> Option<Battery> {
        let v = &self.latest;
        Some(Battery::new(
            v.battery_charge_mah()?,
            v.battery_capacity_mah()?,
            v.voltage_mv(),
        ))
    }

    /// The events the driver handled on its own since it connected (stalls, reconnects, drops
    /// to Passive, encoder glitches) and the newest battery reading: what
    /// [`Base::telemetry`] reports. Reads only the driver's counters: no I/O, no allocation.
    fn read_telemetry(&self) -> Telemetry {
        let s = self.stats();
        let mut events = EventCounts::default();
        for (event, n) in [
            (BaseEvent::Stall, s.watchdog_stops),
            (BaseEvent::StallRecovered, s.stalls_recovered),
            (BaseEvent::Reconnect, s.reconnects),
            (BaseEvent::SafeReentry, s.safe_reentries),
            (BaseEvent::OdometryGlitch, s.odometry_glitches),
        ] {
            events.set(event, n);
        }
        Telemetry {
            events,
            battery: self.battery(),
        }
    }

    /// The OI mode, corrected for firmware that reports it one too high.
    pub fn mode(&self) -> Option<OiMode> {
        self.latest
            .get(35)
            .and_then(|m| OiMode::from_raw(m - self.mode_offset))
    }

    /// Time since the last valid frame.
    pub fn frame_age(&self) -> Duration {
        self.clock.now().saturating_sub(self.last_frame)
    }

    /// The clock the driver measures time on.
    pub fn clock(&self) -> &K {
        &self.clock
    }

    pub fn port(&self) -> &str {
        &self.port
    }

    /// Waits up to `wait` for at least one valid frame; returns how many arrived. Does not
    /// apply the watchdog (see [`Create2::fresh_frame`]).
    pub fn poll(&mut self, wait: Duration) -> Result<usize, DriverError> {
        self.pump(wait, "reading sensors")
    }

    /// Start (→ Passive), stream, then Safe if `safe`. Frames already in flight from before
    /// Start are thrown away so the mode read afterwards is the new one.
    fn handshake(&mut self, safe: bool) -> Result<(), DriverError> {
        self.parser.reset();
        self.odometry.rebase();
        self.latest = SensorValues::default();
        self.send(&Command::Start, "sending Start")?;
        self.send(&Command::stream(&STREAM_IDS)?, "requesting the stream")?;
        self.clock.sleep(Duration::from_millis(30));
        if let Some(link) = self.link.as_mut() {
            let _ = link.clear_input();
        }
        self.parser.reset();
        self.latest = SensorValues::default();
        self.wait_for(
            |d| d.latest.get(35).is_some(),
            "waiting for the first frame",
        )?;
        // After Start the robot is in Passive (1); a 2 means the firmware counts one too high.
        self.mode_offset = (self.latest.get(35).unwrap_or(1) - 1).clamp(0, 1);
        if safe {
            self.send(&Command::Safe, "sending Safe")?;
            // Frames that never show Safe come back as NotSafe, naming the mode they show.
            self.wait_for(|d| d.mode() == Some(OiMode::Safe), "entering Safe mode")?;
        }
        self.events = Events::default();
        self.last_frame = self.clock.now();
        Ok(())
    }

    /// Pumps frames until `done` holds or `connect_timeout` passes.
    fn wait_for(
        &mut self,
        done: impl Fn(&Self) -> bool,
        during: &'static str,
    ) -> Result<(), DriverError> {
        let start = self.clock.now();
        let mut any = false;
        while self.clock.now().saturating_sub(start) < self.settings.connect_timeout {
            any |= self.pump(Duration::from_millis(15), during)? > 0;
            if any && done(self) {
                return Ok(());
            }
        }
        if any {
            return Err(DriverError::NotSafe {
                port: self.port.clone(),
                mode: mode_name(self.mode()),
            });
        }
        Err(DriverError::NoFrames {
            port: self.port.clone(),
            during,
            waited_ms: self.clock.now().saturating_sub(start).as_millis() as u64,
            stats: StatsLine(self.parser.stats()),
        })
    }

    fn send(&mut self, cmd: &Command, during: &'static str) -> Result<(), DriverError> {
        let bytes = cmd.encode()?;
        let link = self.link.as_mut().ok_or_else(|| DriverError::Io {
            port: self.port.clone(),
            during,
            source: std::io::Error::new(IoKind::NotConnected, "no link"),
        })?;
        link.write_all(&bytes)
            .and_then(|_| link.flush())
            .map_err(|source| DriverError::Io {
                port: self.port.clone(),
                during,
                source,
            })
    }

    fn drive(&mut self, (left, right): (i16, i16)) -> Result<(), DriverError> {
        self.send(&Command::drive_direct(left, right)?, "sending Drive Direct")
    }

    /// Reads for up to `wait` and parses; returns the number of valid frames.
    fn pump(&mut self, wait: Duration, during: &'static str) -> Result<usize, DriverError> {
        let port = &self.port;
        let link = self.link.as_mut().ok_or_else(|| DriverError::Io {
            port: port.clone(),
            during,
            source: std::io::Error::new(IoKind::NotConnected, "no link"),
        })?;
        let io = |source| DriverError::Io {
            port: port.clone(),
            during,
            source,
        };
        link.set_read_timeout(wait.max(Duration::from_millis(1)))
            .map_err(io)?;
        let n = match link.read(&mut self.buf) {
            Ok(0) => {
                return Err(io(std::io::Error::new(
                    IoKind::UnexpectedEof,
                    "the port hung up",
                )))
            }
            Ok(n) => n,
            Err(e) if matches!(e.kind(), IoKind::TimedOut | IoKind::WouldBlock) => 0,
            Err(e) if e.kind() == IoKind::Interrupted => 0,
            Err(e) => return Err(io(e)),
        };
        let mut frames = 0;
        let (parser, latest, odometry, events, stop_pressed) = (
            &mut self.parser,
            &mut self.latest,
            &mut self.odometry,
            &mut self.events,
            &mut self.stop_pressed,
        );
        let offset = self.mode_offset;
        parser.feed(&self.buf[..n], |values| {
            frames += 1;
            latest.merge(values);
            if let (Some(l), Some(r)) = (values.left_encoder(), values.right_encoder()) {
                odometry.update(l, r);
            }
            events.bump |= values.bumped().unwrap_or(false);
            events.wheel_drop |= values.wheel_dropped().unwrap_or(false);
            events.cliff |= values.any_cliff().unwrap_or(false);
            *stop_pressed |= values.clean_pressed().unwrap_or(false);
            if let Some(m) = values.get(35) {
                events.passive |= OiMode::from_raw(m - offset) == Some(OiMode::Passive);
            }
        });
        if frames > 0 {
            self.last_frame = self.clock.now();
        }
        Ok(frames)
    }

    /// Reads everything that queued up since the last move, without waiting.
    fn drain(&mut self) -> Result<(), DriverError> {
        for _ in 0..64 {
            let before = self.parser.stats();
            self.pump(Duration::from_millis(1), "draining the stream")?;
            let after = self.parser.stats();
            if after == before {
                break;
            }
        }
        Ok(())
    }

    /// Waits for one new valid frame. No frame for `frame_timeout` (or a hang-up) stops the
    /// wheels and reconnects; the caller's move then goes on from the rebased odometry.
    fn fresh_frame(&mut self, during: &'static str) -> Result<(), DriverError> {
        loop {
            if self.interrupt.load(Ordering::Relaxed) {
                let _ = self.drive((0, 0));
                return Err(DriverError::Interrupted);
            }
            if self.stop_pressed {
                let _ = self.drive((0, 0));
                self.await_release();
                return Err(DriverError::StopButton {
                    port: self.port.clone(),
                });
            }
            let left = self.settings.frame_timeout.saturating_sub(self.frame_age());
            match self.pump(left.min(Duration::from_millis(20)), during) {
                Ok(n) if n > 0 => return Ok(()),
                Ok(_) if self.frame_age() < self.settings.frame_timeout => continue,
                Ok(_) => {
                    self.stats.watchdog_stops += 1;
                    let _ = self.drive((0, 0));
                    // A short stall (the robot or the host busy) ends by itself: wait one
                    // more timeout on the same link, wheels stopped, before reconnecting
                    // (which throws away what is queued).
                    if matches!(self.pump(self.settings.frame_timeout, during), Ok(n) if n > 0) {
                        self.stats.stalls_recovered += 1;
                        continue;
                    }
                    self.recover()?;
                }
                Err(_) => {
                    let _ = self.drive((0, 0));
                    self.recover()?;
                }
            }
        }
    }

    /// After a press of the Clean button, wheels stopped: waits in Safe mode, up to
    /// [`BUTTON_RELEASE_WAIT`], for the button to come up, so that it is not still held when
    /// the robot is left in Passive, where Clean starts the robot's own cleaning. Best effort:
    /// the stop has been made either way.
    fn await_release(&mut self) {
        let start = self.clock.now();
        // Also bounded in reads, for a clock that does not move while the link is read.
        let reads = BUTTON_RELEASE_WAIT.as_millis() / 10;
        for _ in 0..reads {
            if self.latest.clean_pressed() != Some(true)
                || self.clock.now().saturating_sub(start) >= BUTTON_RELEASE_WAIT
            {
                return;
            }
            let wait = Duration::from_millis(20);
            if self
                .pump(wait, "waiting for the Clean button's release")
                .is_err()
            {
                return;
            }
        }
    }

    /// Closes the link, reopens it with doubling backoff, and redoes the handshake.
    fn recover(&mut self) -> Result<(), DriverError> {
        let mut backoff = self.settings.reconnect_backoff;
        let mut last = None;
        for _ in 0..self.settings.reconnect_attempts {
            if self.interrupt.load(Ordering::Relaxed) {
                return Err(DriverError::Interrupted);
            }
            self.link = None;
            self.clock.sleep(backoff);
            backoff = (backoff * 2).min(Duration::from_secs(2));
            match self.connector.connect() {
                Ok(link) => {
                    self.link = Some(link);
                    match self.handshake(true) {
                        Ok(()) => {
                            self.stats.reconnects += 1;
                            return Ok(());
                        }
                        Err(e) => last = Some(e),
                    }
                }
                Err(source) => {
                    last = Some(DriverError::Open {
                        port: self.port.clone(),
                        source,
                    })
                }
            }
        }
        Err(DriverError::ReconnectFailed {
            port: self.port.clone(),
            attempts: self.settings.reconnect_attempts,
            last: Box::new(last.unwrap_or(DriverError::Interrupted)),
        })
    }

    /// Sends Safe after a drop to Passive and waits for it to take.
    fn reenter_safe(&mut self) -> Result<(), DriverError> {
        self.stats.safe_reentries += 1;
        self.send(&Command::Safe, "re-entering Safe")?;
        let start = self.clock.now();
        while self.clock.now().saturating_sub(start) < self.settings.connect_timeout {
            self.fresh_frame("re-entering Safe")?;
            if self.mode() == Some(OiMode::Safe) {
                self.events.passive = false;
                return Ok(());
            }
        }
        Err(DriverError::NotSafe {
            port: self.port.clone(),
            mode: self
                .mode()
                .map_or_else(|| "unknown".into(), |m| m.to_string()),
        })
    }

    /// Gets ready for a move: drains the queue, needs a fresh frame, Safe mode and no wheel
    /// drop, then clears the events so only this move's frames count.
    fn prepare(&mut self) -> Result<(), DriverError> {
        self.drain()
            .or_else(|_| self.recover())
            .and_then(|_| self.fresh_frame("preparing a move"))?;
        if self.latest.wheel_dropped() == Some(true) {
            return Err(DriverError::WheelDrop {
                port: self.port.clone(),
            });
        }
        if self.mode() != Some(OiMode::Safe) {
            self.reenter_safe()?;
        }
        self.events = Events::default();
        Ok(())
    }

    /// Runs one move closed-loop on the encoders. Returns the outcome and leaves the wheels
    /// stopped.
    fn run_move(&mut self, mv: Move) -> Result<Outcome, DriverError> {
        let (l0, r0) = self.odometry.travel_mm();
        let h0 = self.odometry.heading_unwrapped();
        let s = &self.settings;
        let (target, cruise) = match mv {
            Move::Forward(mm) | Move::Back(mm) => (mm, s.speed_mm_s),
            Move::Turn(rad) => (
                rad.abs() * s.geometry.wheel_base_mm / 2.0,
                s.turn_speed_mm_s,
            ),
        };
        let (min, accel, limit) = (s.min_speed_mm_s, s.accel_mm_s2, s.action_timeout);
        let half_base = s.geometry.wheel_base_mm / 2.0;
        let started = self.clock.now();
        let stats0 = self.parser.stats();
        loop {
            self.fresh_frame(mv.name())?;
            let (l, r) = self.odometry.travel_mm();
            let (dl, dr) = (l - l0, r - r0);
            let done = match mv {
                Move::Forward(_) => (dl + dr) / 2.0,
                Move::Back(_) => -(dl + dr) / 2.0,
                Move::Turn(rad) => {
                    (self.odometry.heading_unwrapped() - h0) * rad.signum() * half_base
                }
            };
            let ev = self.events;
            // Backing straight off a cliff is what recovers from one, so a back-off ignores it.
            if ev.wheel_drop || (ev.cliff && !matches!(mv, Move::Back(_))) {
                self.drive((0, 0))?;
                self.stats.cliffs += 1;
                return Ok(Outcome::Cliff);
            }
            if ev.passive && self.mode() == Some(OiMode::Passive) {
                // Dropped to Passive for another reason (charger, a command from elsewhere).
                self.drive((0, 0))?;
                self.reenter_safe()?;
                continue;
            }
            if ev.bump && matches!(mv, Move::Forward(_)) {
                self.drive((0, 0))?;
                self.stats.bumps += 1;
                return Ok(Outcome::Bumper);
            }
            let remaining = target - done;
            if remaining <= END_TOLERANCE_MM {
                self.drive((0, 0))?;
                return Ok(match mv {
                    Move::Turn(_) => Outcome::Turned,
                    _ => Outcome::Moved,
                });
            }
            if self.clock.now().saturating_sub(started) > limit {
                self.drive((0, 0))?;
                let stats = self.parser.stats();
                let lossy = stats.bad_frames() > stats0.bad_frames()
                    || stats.skipped_bytes > stats0.skipped_bytes;
                return Err(DriverError::Stuck {
                    port: self.port.clone(),
                    action: mv.name(),
                    limit_s: limit.as_secs_f64(),
                    progress: format!("{done:.0} of {target:.0} mm of wheel travel"),
                    stats: Box::new(StatsLine(stats)),
                    hint: if lossy {
                        "frames were damaged or lost during the move: check the cable and the baud rate"
                    } else {
                        "wheels stuck?"
                    },
                });
            }
            let v = motion::ramp_speed(done, remaining, cruise, min, accel);
            let wheels = match mv {
                Move::Forward(_) => motion::straight(v, dr - dl, 2.0),
                Move::Back(_) => motion::straight(-v, -(dr - dl), 2.0),
                Move::Turn(rad) => motion::spin(v * rad.signum()),
            };
            self.drive(wheels)?;
        }
    }

    /// After a bump or cliff: back off a little (re-entering Safe first if the robot dropped
    /// to Passive), best effort.
    fn back_off(&mut self) -> Result<(), DriverError> {
        if self.latest.wheel_dropped() == Some(true) {
            return Ok(());
        }
        if self.mode() != Some(OiMode::Safe) {
            self.reenter_safe()?;
        }
        self.events = Events::default();
        let mm = self.settings.backoff_mm;
        match self.run_move(Move::Back(mm))? {
            // Backing into a cliff: stop there.
            Outcome::Cliff => self.drive((0, 0)),
            _ => Ok(()),
        }
    }

    /// Stops the wheels, pauses the stream and reads until it has been quiet for 50 ms, so
    /// that every frame the robot sent has been counted (the soak benchmark's frame audit).
    /// [`Create2::resume_stream`] undoes it.
    pub fn quiesce(&mut self) -> Result<(), DriverError> {
        self.drive((0, 0))?;
        self.send(&Command::PauseStream(false), "pausing the stream")?;
        let mut quiet_since = self.clock.now();
        while self.clock.now().saturating_sub(quiet_since) < Duration::from_millis(50) {
            if self.pump(Duration::from_millis(10), "draining the stream")? > 0 {
                quiet_since = self.clock.now();
            }
        }
        Ok(())
    }

    /// Resumes the stream after [`Create2::quiesce`].
    pub fn resume_stream(&mut self) -> Result<(), DriverError> {
        self.send(&Command::PauseStream(true), "resuming the stream")?;
        self.last_frame = self.clock.now();
        Ok(())
    }

    /// Stops, then leaves the robot in Passive (Start). Also done on drop, best effort.
    pub fn close(mut self) -> Result<(), DriverError> {
        self.park()
    }

    fn park(&mut self) -> Result<(), DriverError> {
        if self.link.is_none() {
            return Ok(());
        }
        self.drive((0, 0))?;
        self.send(&Command::PauseStream(false), "pausing the stream")?;
        self.send(&Command::Start, "returning to Passive")?;
        self.link = None;
        Ok(())
    }
}

impl<C: Connector, K: Clock> Drop for Create2<C, K> {
    fn drop(&mut self) {
        let _ = self.park();
    }
}

impl<C: Connector, K: Clock> ErrorType for Create2<C, K> {
    type Error = DriverError;
}

impl<C: Connector, K: Clock> Create2<C, K> {
    /// One action with its safety rules (see [`Base::execute`]).
    fn act(&mut self, action: Action) -> Result<Outcome, DriverError> {
        self.prepare()?;
        let outcome = match action {
            Action::Stay => {
                self.drive((0, 0))?;
                Outcome::Stayed
            }
            Action::Left => self.run_move(Move::Turn(self.settings.turn_rad))?,
            Action::Right => self.run_move(Move::Turn(-self.settings.turn_rad))?,
            Action::Forward => self.run_move(Move::Forward(self.settings.step_mm))?,
        };
        // A stay reads no move's frames: the newest frame says whether the cliff is still there.
        let cliff = outcome == Outcome::Cliff
            || (action == Action::Stay && self.latest.any_cliff() == Some(true));
        self.cliff_ticks = if cliff { self.cliff_ticks + 1 } else { 0 };
        if self.cliff_ticks >= CLIFF_LIMIT {
            self.drive((0, 0))?;
            return Err(DriverError::Cliff {
                port: self.port.clone(),
                ticks: self.cliff_ticks,
                limit: CLIFF_LIMIT,
            });
        }
        if outcome.is_collision() {
            self.back_off()?;
        }
        Ok(outcome)
    }
}

impl<C: Connector, K: Clock> Base for Create2<C, K> {
    fn execute(&mut self, action: Action) -> Result<Outcome, DriverError> {
        self.act(action)
    }

    fn pose(&self) -> Option<Pose> {
        Some(self.odometry.pose())
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.drive((0, 0))
    }

    fn set_move_sizes(&mut self, step_m: f32, turn_deg: f32) -> bool {
        self.settings.step_mm = f64::from(step_m) * 1000.0;
        self.settings.turn_rad = f64::from(turn_deg).to_radians();
        true
    }

    /// Always known: the driver's event counters since it connected and the newest battery
    /// reading (none until a frame brought one), as they stand now, a failed action's
    /// included (what it went through is what its log and summary need most).
    fn telemetry(&self) -> Option<Telemetry> {
        Some(self.read_telemetry())
    }
}

/// How long [`stop_robot`] waits for the robot to answer its query.
pub const STOP_CONFIRM_TIMEOUT: Duration = Duration::from_millis(300);

/// What [`stop_robot`] learned after sending its commands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopOutcome {
    /// The robot answered the query (packets 35, 41, 42): its mode (None: a value that is no
    /// mode) and the wheel speeds it was last asked for, mm/s.
    Answered {
        mode: Option<OiMode>,
        right_mm_s: i16,
        left_mm_s: i16,
    },
    /// The commands were written, but no full answer came within [`STOP_CONFIRM_TIMEOUT`]
    /// (a robot that is off or asleep, a cable that is unplugged): `received` bytes of 5.
    NoReply { received: usize },
}

impl StopOutcome {
    /// True when the robot said it is in Passive with both wheels asked for 0.
    pub fn confirmed(&self) -> bool {
        matches!(
            self,
            StopOutcome::Answered {
                mode: Some(OiMode::Passive),
                right_mm_s: 0,
                left_mm_s: 0
            }
        )
    }
}

impl std::fmt::Display for StopOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            StopOutcome::Answered {
                mode,
                right_mm_s,
                left_mm_s,
            } => write!(
                f,
                "the robot answered: mode {}, wheels asked for {right_mm_s}/{left_mm_s} mm/s (right/left)",
                mode_name(mode)
            ),
            StopOutcome::NoReply { received: 0 } => f.write_str("no reply from the robot"),
            StopOutcome::NoReply { received } => write!(
                f,
                "no full reply from the robot ({received} of 5 bytes in {} ms)",
                STOP_CONFIRM_TIMEOUT.as_millis()
            ),
        }
    }
}

/// Stops the wheels and leaves the robot in Passive, with no handshake and no stream: for a
/// service manager to run after the run process ended however it ended (a SIGKILL or the OOM
/// killer leaves no time to park, and the OI has no watchdog: the wheels would turn on at the
/// last command). Sends Drive Direct 0/0, pauses any stream, then Start (→ Passive), and asks
/// the robot for its mode and requested wheel speeds (Query List 35, 41, 42) to confirm:
/// writing is all a serial line can promise, so the answer, or its absence, is returned.
pub fn stop_robot<C: Connector>(connector: &mut C) -> Result<StopOutcome, DriverError> {
    let port = connector.name();
    let mut link = connector.connect().map_err(|source| DriverError::Open {
        port: port.clone(),
        source,
    })?;
    let io = |during: &'static str| {
        let port = port.clone();
        move |source| DriverError::Io {
            port,
            during,
            source,
        }
    };
    for (cmd, during) in [
        (Command::drive_direct(0, 0)?, "sending Drive Direct 0/0"),
        (Command::PauseStream(false), "pausing the stream"),
        (Command::Start, "returning to Passive"),
    ] {
        let bytes = cmd.encode()?;
        link.write_all(&bytes)
            .and_then(|_| link.flush())
            .map_err(io(during))?;
    }
    // A stream frame already on its way when the pause arrived must not be read as the answer.
    std::thread::sleep(Duration::from_millis(20));
    link.clear_input().map_err(io("clearing the input"))?;
    let ids = [35u8, 41, 42];
    let mut list = heapless::Vec::new();
    for id in ids {
        // MAX_IDS is far above 3: nothing is dropped.
        let _ = list.push(id);
    }
    let query = Command::QueryList(list);
    link.write_all(&query.encode()?)
        .and_then(|_| link.flush())
        .map_err(io("asking for the mode (Query List 35, 41, 42)"))?;
    let mut answer = [0u8; 5];
    let mut received = 0;
    let deadline = std::time::Instant::now() + STOP_CONFIRM_TIMEOUT;
    while received < answer.len() {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return Ok(StopOutcome::NoReply { received });
        }
        link.set_read_timeout(left.min(Duration::from_millis(50)))
            .map_err(io("waiting for the answer"))?;
        match link.read(&mut answer[received..]) {
            // A pty whose other side is gone reads 0 bytes: nobody will answer.
            Ok(0) => return Ok(StopOutcome::NoReply { received }),
            Ok(n) => received += n,
            Err(e) if matches!(e.kind(), IoKind::TimedOut | IoKind::WouldBlock) => {}
            Err(e) if e.kind() == IoKind::Interrupted => {}
            Err(e) => return Err(io("waiting for the answer")(e)),
        }
    }
    let mut values = SensorValues::default();
    let mut at = 0;
    for id in ids {
        match values.decode(id, &answer[at..]) {
            Some(n) => at += n,
            None => return Ok(StopOutcome::NoReply { received }),
        }
    }
    let wheel = |id| values.get(id).map_or(0, |v| v as i16);
    Ok(StopOutcome::Answered {
        mode: values.oi_mode(),
        right_mm_s: wheel(41),
        left_mm_s: wheel(42),
    })
}

/// A mode for messages: its name, or what stood in its place.
fn mode_name(mode: Option<OiMode>) -> String {
    mode.map_or_else(|| "no valid mode".to_string(), |m| m.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::create2::packet::data_len;

    #[test]
    fn the_stream_fits_a_15_ms_frame_at_115200_baud() {
        // docs/create2.md, "Stream frames": too many packets for the baud rate corrupts the
        // stream; keep a frame under 172 bytes.
        let body: usize = STREAM_IDS.iter().map(|&id| 1 + data_len(id).unwrap()).sum();
        assert!(body + 3 < 172, "{} bytes", body + 3);
        assert_eq!(body + 3, 37);
    }
}
