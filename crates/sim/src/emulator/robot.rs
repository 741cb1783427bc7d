//! The emulated Create 2 as a pure state machine: bytes in through a [`CommandDecoder`], time
//! in through [`EmulatedRobot::advance`], bytes out appended to the caller's buffer. No I/O and
//! no clock of its own, so the unit tests drive it exactly and the pty runner only moves bytes.
//!
//! The rules follow iRobot's Create 2 Open Interface specification: Off after power-on (only
//! Start, and Reset, do anything); Passive answers sensors but ignores drive commands; Safe
//! drives but on a cliff or wheel drop stops and drops to Passive; Full has no safety. The body is a disc in a
//! [`Building`]; a move whose disc would touch a wall does not happen and presses the bumper.

use crate::robot::{write_pose, PoseHandle};
use nalgebra::{Point2, UnitComplex, Vector2};
use std::sync::Arc;
use vmsr_runtime::create2::odometry::Geometry;
use vmsr_runtime::create2::opcode::{Command, CommandDecoder, Decoded, MAX_SPEED_MM_S};
use vmsr_runtime::create2::packet::{members, OiMode, SensorValues, MAX_PACKET_ID};
use vmsr_runtime::create2::parser::encode_frame;
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;

/// Emulated seconds between stream frames (the OI sends one every 15 ms).
pub const FRAME_PERIOD_S: f64 = 0.015;
/// Longest physics substep: 1 ms moves a wheel at most 0.5 mm, far less than a wall cell, so
/// nothing tunnels and the robot stops within half a millimetre of a wall.
pub const SUBSTEP_S: f64 = 0.001;
/// What a Create 2 prints after Reset (7), as captured from a real one by pycreate2's author.
pub const RESET_BANNER: &str = "bl-start\r\nSTR730\r\nbootloader id: #x47186549 82ECCFFF\r\n\
bootloader info rev: #xF000\r\nbootloader rev: #x0001\r\n2007-05-14-1715-L   \r\n\
Roomba by iRobot!\r\nstr730\r\n2012-03-22-1549-L   \r\nbattery-current-zero 252\r\n\
2012-03-22-1549-L   \r\nr3_robot/tags/release-3.4.0:4183 CLEAN\r\n\r\n\
bootloader id: 4718 6549 82EC CFFF \r\nassembly: 3.3\r\nrevision: 0\r\nflash version: 10\r\n\
flash info crc passed: 1\r\n\r\nprocessor-sleep\r\n";

/// Battery capacity reported in packet 26, mAh.
const CAPACITY_MAH: f64 = 2696.0;
/// Distance at which a light bumper starts to see a wall, metres from the body's edge.
const LIGHT_RANGE_M: f32 = 0.15;
/// A light bumper bit is set when a wall is closer than this to the body's edge, metres.
const LIGHT_BIT_M: f32 = 0.05;
/// How far ahead of the body the bumper probes for contact, metres.
const BUMP_PROBE_M: f32 = 0.002;

/// Conditions the fault switches impose on the body (cliff and wheel-drop sensors).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Hazards {
    /// Cliff left, front-left, front-right, right (packets 9-12).
    pub cliff: [bool; 4],
    /// Wheel dropped: left, right (packet 7 bits 3 and 2).
    pub wheel_drop: [bool; 2],
}

impl Hazards {
    /// Anything that makes Safe mode stop and drop to Passive.
    pub fn any(&self) -> bool {
        self.cliff.iter().chain(&self.wheel_drop).any(|&b| b)
    }
}

/// What the robot did with its input, for diagnosis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RobotCounters {
    /// Whole commands decoded (acted on or not).
    pub commands: u64,
    /// Bytes outside any command (not an opcode), which the OI ignores.
    pub ignored_bytes: u64,
    /// Whole commands whose data was out of range.
    pub invalid_commands: u64,
    /// Commands the mode did not allow (a drive in Passive, anything but Start in Off).
    pub refused_commands: u64,
    /// Stream frames produced.
    pub frames: u64,
    /// Safe-mode safety stops (cliff or wheel drop).
    pub safety_stops: u64,
    /// Physics substeps in which the disc was blocked by a wall.
    pub blocked_steps: u64,
}

/// The emulated robot. Wheel speeds are mm/s, positive forward; the pose is in metres and
/// radians and is published through the [`PoseHandle`] after every [`EmulatedRobot::advance`].
pub struct EmulatedRobot {
    building: Arc<Building>,
    pose_handle: PoseHandle,
    radius_m: f32,
    geometry: Geometry,
    decoder: CommandDecoder,
    /// The first bytes of the command being received, to clamp an out-of-range drive.
    drive_bytes: heapless::Vec<u8, 5>,
    mode: OiMode,
    /// Wheel speeds being driven, mm/s (left, right).
    wheels: (f64, f64),
    /// Packets 39-42: requested velocity, radius, right, left.
    requested: [i16; 4],
    x: f64,
    y: f64,
    heading: f64,
    encoders: (i16, i16),
    /// Fractions of a count not yet on the encoders (left, right).
    encoder_rest: (f64, f64),
    /// Packets 19 and 20 accumulate until read.
    distance_mm: f64,
    angle_rad: f64,
    /// Bumper bits (packet 7 bits 0-1) from the last advance.
    bumps: u8,
    moved_forward: bool,
    hazards: Hazards,
    /// Buttons held down (packet 18: bit 0 Clean, 1 Spot, 2 Dock, ...). Only reported: the
    /// emulator has no cleaning behaviour for Clean to start in Passive.
    buttons: u8,
    mode_off_by_one: bool,
    interframe_text: Vec<u8>,
    stream: heapless::Vec<u8, { vmsr_runtime::create2::opcode::MAX_IDS }>,
    stream_paused: bool,
    /// Emulated seconds until the next stream frame.
    next_frame_s: f64,
    leds: (u8, u8, u8),
    songs: [Option<f64>; 5],
    song_number: u8,
    song_left_s: f64,
    baud_code: u8,
    charge_mah: f64,
    time_s: f64,
    counters: RobotCounters,
}

impl EmulatedRobot {
    /// A robot powered on (mode Off) at `start`, publishing its pose through `pose`.
    pub fn new(
        building: Arc<Building>,
        pose: PoseHandle,
        start: Pose,
        radius_m: f32,
        geometry: Geometry,
    ) -> EmulatedRobot {
        write_pose(&pose, start);
        EmulatedRobot {
            building,
            pose_handle: pose,
            radius_m,
            geometry,
            decoder: CommandDecoder::new(),
            drive_bytes: heapless::Vec::new(),
            mode: OiMode::Off,
            wheels: (0.0, 0.0),
            requested: [0; 4],
            x: start.x as f64,
            y: start.y as f64,
            heading: start.heading as f64,
            encoders: (0, 0),
            encoder_rest: (0.0, 0.0),
            distance_mm: 0.0,
            angle_rad: 0.0,
            bumps: 0,
            moved_forward: false,
            hazards: Hazards::default(),
            buttons: 0,
            mode_off_by_one: false,
            interframe_text: Vec::new(),
            stream: heapless::Vec::new(),
            stream_paused: false,
            next_frame_s: FRAME_PERIOD_S,
            leds: (0, 0, 0),
            songs: [None; 5],
            song_number: 0,
            song_left_s: 0.0,
            baud_code: 11,
            charge_mah: super::pty::DEFAULT_BATTERY_PERCENT / 100.0 * CAPACITY_MAH,
            time_s: 0.0,
            counters: RobotCounters::default(),
        }
    }

    pub fn mode(&self) -> OiMode {
        self.mode
    }

    /// Wheel speeds being driven, mm/s (left, right).
    pub fn wheel_speeds(&self) -> (f64, f64) {
        self.wheels
    }

    /// Encoder counts (left, right), as packets 43 and 44 report them.
    pub fn encoders(&self) -> (i16, i16) {
        self.encoders
    }

    /// Sets the encoder counts (a robot that has driven a while: wrap tests start near ±32768).
    pub fn set_encoders(&mut self, counts: (i16, i16)) {
        self.encoders = counts;
    }

    /// Sets the battery's charge, percent of its capacity (clamped to 0..=100); it drains
    /// from there with the current the wheels draw.
    pub fn set_battery_percent(&mut self, percent: f64) {
        self.charge_mah = percent.clamp(0.0, 100.0) / 100.0 * CAPACITY_MAH;
    }

    pub fn pose(&self) -> Pose {
        Pose::new(self.x as f32, self.y as f32, self.heading as f32)
    }

    pub fn counters(&self) -> RobotCounters {
        self.counters
    }

    /// Emulated seconds since power-on.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// True while a Stream is set and not paused (frames will come).
    pub fn is_streaming(&self) -> bool {
        !self.stream.is_empty() && !self.stream_paused
    }

    /// LEDs (bits, colour, intensity) and the baud code last asked for: stored, not acted on.
    pub fn leds_and_baud(&self) -> ((u8, u8, u8), u8) {
        (self.leds, self.baud_code)
    }

    /// Sets the cliff and wheel-drop sensors; in Safe mode a hazard stops the robot at once.
    pub fn set_hazards(&mut self, hazards: Hazards) {
        self.hazards = hazards;
        self.apply_safety();
    }

    /// The buttons held down, as packet 18 reports them (bit 0 Clean).
    pub fn set_buttons(&mut self, buttons: u8) {
        self.buttons = buttons;
    }

    /// Reports OI mode one too high in packet 35, as some 600-series firmware does.
    pub fn set_mode_off_by_one(&mut self, on: bool) {
        self.mode_off_by_one = on;
    }

    /// ASCII text sent before every stream frame (empty: none), like firmware chatter.
    pub fn set_interframe_text(&mut self, text: &[u8]) {
        if self.interframe_text != text {
            self.interframe_text = text.to_vec();
        }
    }

    /// Drops to Passive as the firmware does on a charger or an overcurrent: wheels stop.
    pub fn force_passive(&mut self) {
        if matches!(self.mode, OiMode::Safe | OiMode::Full) {
            self.set_mode(OiMode::Passive);
        }
    }

    /// Forgets a half-received command (the link went away mid-command).
    pub fn reset_link(&mut self) {
        self.decoder = CommandDecoder::new();
    }

    /// One byte from the host; any reply is appended to `out`.
    pub fn feed(&mut self, byte: u8, out: &mut Vec<u8>) {
        if !self.decoder.is_pending() {
            self.drive_bytes.clear();
        }
        if self.drive_bytes.len() < self.drive_bytes.capacity() {
            let _ = self.drive_bytes.push(byte);
        }
        match self.decoder.push(byte) {
            Decoded::Pending => {}
            Decoded::Ignored(_) => self.counters.ignored_bytes += 1,
            Decoded::Invalid(_) => {
                self.counters.commands += 1;
                // The wheels clamp an out-of-range speed rather than ignore it.
                match clamped_drive(&self.drive_bytes) {
                    Some(cmd) => self.execute(cmd, out),
                    None => self.counters.invalid_commands += 1,
                }
            }
            Decoded::Command(cmd) => {
                self.counters.commands += 1;
                self.execute(cmd, out);
            }
        }
    }

    fn execute(&mut self, cmd: Command, out: &mut Vec<u8>) {
        let awake = self.mode != OiMode::Off;
        let drivable = matches!(self.mode, OiMode::Safe | OiMode::Full);
        match cmd {
            Command::Start => self.set_mode(OiMode::Passive),
            Command::Reset => {
                out.extend_from_slice(RESET_BANNER.as_bytes());
                self.set_mode(OiMode::Off);
                self.stream.clear();
                self.songs = [None; 5];
            }
            _ if !awake => self.counters.refused_commands += 1,
            Command::Stop => {
                self.set_mode(OiMode::Off);
                self.stream.clear();
            }
            Command::Baud(code) => self.baud_code = code,
            Command::Safe => {
                self.set_mode(OiMode::Safe);
                self.apply_safety();
            }
            Command::Full => self.set_mode(OiMode::Full),
            Command::Power => self.set_mode(OiMode::Passive),
            Command::Drive { .. } | Command::DriveDirect { .. } | Command::DrivePwm { .. }
                if !drivable =>
            {
                self.counters.refused_commands += 1
            }
            Command::Drive { velocity, radius } => {
                self.requested = [velocity, radius, 0, 0];
                let (l, r) = drive_to_wheels(velocity, radius, self.geometry.wheel_base_mm);
                self.requested[2] = r.round() as i16;
                self.requested[3] = l.round() as i16;
                self.wheels = (l, r);
            }
            Command::DriveDirect { right, left } => {
                let (l, r) = (clamp_speed(left as f64), clamp_speed(right as f64));
                self.requested = [((l + r) / 2.0) as i16, 0, r as i16, l as i16];
                self.wheels = (l, r);
            }
            Command::DrivePwm { right, left } => {
                // No motor model: full PWM is taken as full speed.
                let speed = |p: i16| clamp_speed(p as f64 / 255.0 * MAX_SPEED_MM_S as f64);
                self.wheels = (speed(left), speed(right));
                self.requested = [0; 4];
            }
            Command::Leds {
                bits,
                colour,
                intensity,
            } => self.leds = (bits, colour, intensity),
            Command::Song { number, notes } => {
                let seconds = notes.iter().map(|&(_, d)| d as f64 / 64.0).sum();
                if let Some(slot) = self.songs.get_mut(number as usize) {
                    *slot = Some(seconds);
                }
            }
            Command::Play(number) => {
                if let Some(Some(seconds)) = self.songs.get(number as usize) {
                    self.song_number = number;
                    self.song_left_s = *seconds;
                }
            }
            Command::Sensors(id) => self.answer(&[id], out),
            Command::QueryList(ids) => self.answer(&ids, out),
            Command::Stream(ids) => {
                self.stream = ids;
                self.stream_paused = false;
                self.next_frame_s = FRAME_PERIOD_S;
            }
            Command::PauseStream(resume) => {
                if resume && self.stream_paused {
                    self.next_frame_s = FRAME_PERIOD_S;
                }
                self.stream_paused = !resume;
            }
        }
    }

    fn set_mode(&mut self, mode: OiMode) {
        if !matches!(mode, OiMode::Safe | OiMode::Full) {
            self.wheels = (0.0, 0.0);
            self.requested = [0; 4];
        }
        self.mode = mode;
    }

    /// Safe mode's rule (OI spec): a dropped wheel, or a cliff while moving forward (or
    /// backward on a radius under the robot's own), stops the wheels and drops to Passive.
    /// Backing straight away from a cliff is allowed: that is how a driver recovers.
    fn apply_safety(&mut self) {
        let (l, r) = self.wheels;
        let forward = l + r > 0.0;
        let tight_backward = l + r < 0.0 && (l - r).abs() > 1e-9 && {
            // Turning radius of the wheel centre line, mm.
            let radius = (self.geometry.wheel_base_mm / 2.0) * ((l + r) / (r - l)).abs();
            radius < self.radius_m as f64 * 1000.0
        };
        let cliff = self.hazards.cliff.iter().any(|&c| c) && (forward || tight_backward);
        let dropped = self.hazards.wheel_drop.iter().any(|&d| d);
        if self.mode == OiMode::Safe && (cliff || dropped) {
            self.counters.safety_stops += 1;
            self.set_mode(OiMode::Passive);
        }
    }

    /// Raw data of `ids` back to back (Sensors and Query List), no framing.
    fn answer(&mut self, ids: &[u8], out: &mut Vec<u8>) {
        let values = self.values();
        let mut data: heapless::Vec<u8, 128> = heapless::Vec::new();
        for &id in ids {
            data.clear();
            // Every id passed the decoder's validation; the largest group is 80 bytes.
            if values.encode(id, &mut data) {
                out.extend_from_slice(&data);
            }
        }
        self.consume(ids);
    }

    /// Packets 19 and 20 restart from zero once read.
    fn consume(&mut self, ids: &[u8]) {
        for m in ids.iter().filter_map(|&id| members(id)).flatten() {
            match m {
                19 => self.distance_mm = 0.0,
                20 => self.angle_rad = 0.0,
                _ => {}
            }
        }
    }

    /// Advances emulated time by `dt_s`: physics in substeps, the safety rule, the song clock,
    /// and a stream frame (appended to `out`) every 15 ms while streaming.
    pub fn advance(&mut self, dt_s: f64, out: &mut Vec<u8>) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        self.apply_safety();
        let mut left = dt_s;
        let mut blocked_bumps = 0u8;
        let mut moved_forward = false;
        while left > 1e-12 {
            let streaming = self.is_streaming() && self.mode != OiMode::Off;
            let mut step = left.min(SUBSTEP_S);
            if streaming {
                step = step.min(self.next_frame_s);
            }
            let (bumps, forward) = self.integrate(step);
            blocked_bumps |= bumps;
            moved_forward |= forward;
            left -= step;
            self.time_s += step;
            if streaming {
                self.next_frame_s -= step;
                if self.next_frame_s <= 1e-12 {
                    self.next_frame_s += FRAME_PERIOD_S;
                    self.frame(out);
                }
            }
        }
        self.bumps = blocked_bumps | self.contact_bumps();
        self.moved_forward = moved_forward;
        self.song_left_s = (self.song_left_s - dt_s).max(0.0);
        let current_a = self.current_ma().abs() / 1000.0;
        self.charge_mah = (self.charge_mah - current_a * dt_s / 3.6).max(0.0);
        write_pose(&self.pose_handle, self.pose());
    }

    /// One physics substep of the differential drive. Returns the bumper bits of a blocked
    /// move (0 if it moved) and whether the body moved forward.
    fn integrate(&mut self, dt: f64) -> (u8, bool) {
        let (vl, vr) = self.wheels;
        if vl == 0.0 && vr == 0.0 {
            return (0, false);
        }
        let (dl, dr) = (vl * dt, vr * dt);
        let d_m = (dl + dr) / 2000.0;
        let dtheta = (dr - dl) / self.geometry.wheel_base_mm;
        let mid = self.heading + dtheta / 2.0;
        // The same step as the driver's odometry (its bits too: see `Odometry`).
        let next = Point2::new(self.x, self.y) + UnitComplex::new(mid) * Vector2::new(d_m, 0.0);
        let (nx, ny) = (next.x, next.y);
        let moves = d_m.abs() > 0.0;
        if moves
            && !self
                .building
                .disc_is_free(nx as f32, ny as f32, self.radius_m)
        {
            self.counters.blocked_steps += 1;
            let bumps = match self.contact_bumps() {
                // Blocked driving forward with the contact just outside the probes: the front.
                0 if d_m > 0.0 => 0b11,
                b => b,
            };
            return (bumps, false);
        }
        self.x = nx;
        self.y = ny;
        self.heading = wrap(self.heading + dtheta);
        self.distance_mm += (dl + dr) / 2.0;
        self.angle_rad += dtheta;
        let mm = self.geometry.mm_per_count;
        let (cl, rest_l) = whole_counts(self.encoder_rest.0 + dl / mm);
        let (cr, rest_r) = whole_counts(self.encoder_rest.1 + dr / mm);
        self.encoder_rest = (rest_l, rest_r);
        self.encoders = (
            self.encoders.0.wrapping_add(cl),
            self.encoders.1.wrapping_add(cr),
        );
        (0, d_m > 0.0)
    }

    /// Bumper bits for walls touching the front half of the body: a wall ahead presses both,
    /// one to the side of the heading presses that side.
    fn contact_bumps(&self) -> u8 {
        let blocked = |deg: f64| {
            let a = self.heading + deg.to_radians();
            let d = BUMP_PROBE_M as f64;
            !self.building.disc_is_free(
                (self.x + d * a.cos()) as f32,
                (self.y + d * a.sin()) as f32,
                self.radius_m,
            )
        };
        let (l, front, r) = (blocked(50.0), blocked(0.0), blocked(-50.0));
        match (l, front, r) {
            // A corner ahead and to one side presses that side.
            (true, true, false) | (true, false, false) => 0b10,
            (false, true, true) | (false, false, true) => 0b01,
            (false, false, false) => 0,
            // Straight ahead, or both sides at once.
            _ => 0b11,
        }
    }

    /// Distance from the body's edge to a wall along `deg` from the heading, metres, up to
    /// [`LIGHT_RANGE_M`] (None: nothing in range).
    fn ray(&self, deg: f64) -> Option<f32> {
        let a = self.heading + deg.to_radians();
        let (c, s) = (a.cos() as f32, a.sin() as f32);
        let (x, y, r) = (self.x as f32, self.y as f32, self.radius_m);
        let step = 0.01;
        let mut d = 0.0;
        while d <= LIGHT_RANGE_M {
            let k = r + d;
            if !self.building.disc_is_free(x + k * c, y + k * s, 0.0) {
                return Some(d);
            }
            d += step;
        }
        None
    }

    fn current_ma(&self) -> f64 {
        -(150.0 + 0.4 * (self.wheels.0.abs() + self.wheels.1.abs()))
    }

    /// Every sensor packet 7..=58 as the wire would carry it now.
    pub fn values(&self) -> SensorValues {
        let mut v = SensorValues::default();
        for id in 7..=MAX_PACKET_ID {
            v.set(id, 0);
        }
        let h = &self.hazards;
        let drops = (u8::from(h.wheel_drop[1]) << 2) | (u8::from(h.wheel_drop[0]) << 3);
        v.set(7, (self.bumps | drops) as i32);
        for (k, &cliff) in h.cliff.iter().enumerate() {
            v.set(9 + k as u8, cliff as i32);
            // Cliff signals: bright floor, dark drop.
            v.set(28 + k as u8, if cliff { 40 } else { 2600 });
        }
        v.set(18, i32::from(self.buttons));
        v.set(19, self.distance_mm.round().clamp(-32768.0, 32767.0) as i32);
        v.set(
            20,
            self.angle_rad.to_degrees().round().clamp(-32768.0, 32767.0) as i32,
        );
        v.set(21, 0);
        let charge = self.charge_mah / CAPACITY_MAH;
        v.set(22, (14_400.0 + 2_400.0 * charge) as i32);
        v.set(23, self.current_ma().round() as i32);
        v.set(24, 28);
        v.set(25, self.charge_mah.round() as i32);
        v.set(26, CAPACITY_MAH as i32);
        // The wall sensor looks to the right of the heading.
        let wall = self.ray(-90.0);
        v.set(8, wall.is_some_and(|d| d < LIGHT_BIT_M) as i32);
        v.set(27, light_signal(wall) as i32 / 4);
        v.set(34, 0);
        let mode = self.mode.raw() + u8::from(self.mode_off_by_one);
        v.set(35, mode as i32);
        v.set(36, self.song_number as i32);
        v.set(37, (self.song_left_s > 0.0) as i32);
        v.set(38, self.stream.len() as i32);
        for (k, &r) in self.requested.iter().enumerate() {
            v.set(39 + k as u8, r as i32);
        }
        v.set(43, self.encoders.0 as i32);
        v.set(44, self.encoders.1 as i32);
        // Light bumpers left to right: 65, 38, 12 degrees either side of the heading.
        let mut bits = 0;
        for (k, deg) in [65.0, 38.0, 12.0, -12.0, -38.0, -65.0]
            .into_iter()
            .enumerate()
        {
            let d = self.ray(deg);
            if d.is_some_and(|d| d < LIGHT_BIT_M) {
                bits |= 1 << k;
            }
            v.set(46 + k as u8, light_signal(d) as i32);
        }
        v.set(45, bits);
        let motor = |s: f64| (s * 0.6).round() as i32;
        v.set(54, motor(self.wheels.0));
        v.set(55, motor(self.wheels.1));
        v.set(58, self.moved_forward as i32);
        v
    }

    fn frame(&mut self, out: &mut Vec<u8>) {
        let values = self.values();
        // A stream too long for one frame sends nothing, as the OI's garbled output would be
        // useless anyway; the decoder admits at most 64 ids, so only huge groups get here.
        if let Some(frame) = encode_frame(&self.stream, &values) {
            out.extend_from_slice(&self.interframe_text);
            out.extend_from_slice(&frame);
            self.counters.frames += 1;
            let ids = self.stream.clone();
            self.consume(&ids);
        }
    }
}

/// Signal strength 0-4095 of a light sensor seeing a wall at `d` metres (None: nothing).
fn light_signal(d: Option<f32>) -> u16 {
    match d {
        Some(d) => {
            let near = (1.0 - d / LIGHT_RANGE_M).clamp(0.0, 1.0);
            (4095.0 * near * near) as u16
        }
        None => 0,
    }
}

/// A Drive, Drive Direct or Drive PWM whose values were out of range, with them clamped.
fn clamped_drive(bytes: &[u8]) -> Option<Command> {
    use vmsr_runtime::create2::opcode::op;
    let [opcode, a, b, c, d] = *bytes else {
        return None;
    };
    let (first, second) = (i16::from_be_bytes([a, b]), i16::from_be_bytes([c, d]));
    let speed = |v: i16| v.clamp(-MAX_SPEED_MM_S, MAX_SPEED_MM_S);
    Some(match opcode {
        op::DRIVE => Command::Drive {
            velocity: speed(first),
            radius: second,
        },
        op::DRIVE_DIRECT => Command::DriveDirect {
            right: speed(first),
            left: speed(second),
        },
        op::DRIVE_PWM => Command::DrivePwm {
            right: first.clamp(-255, 255),
            left: second.clamp(-255, 255),
        },
        _ => return None,
    })
}

fn clamp_speed(v: f64) -> f64 {
    let max = MAX_SPEED_MM_S as f64;
    v.clamp(-max, max)
}

/// Whole counts in `x` (toward zero) and the fraction left.
fn whole_counts(x: f64) -> (i16, f64) {
    let whole = x.trunc();
    (whole as i16, x - whole)
}

fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    let a = (a + PI).rem_euclid(2.0 * PI) - PI;
    if a <= -PI {
        a + 2.0 * PI
    } else {
        a
    }
}

/// Wheel speeds (left, right) mm/s for Drive (137): straight for 0x8000/0x7FFF, spin in place
/// for -1 (clockwise) and +1 (counter-clockwise), otherwise an arc of `radius` mm about a
/// point to the left (positive) or right (negative). The faster wheel is held to 500 mm/s.
pub fn drive_to_wheels(velocity: i16, radius: i16, wheel_base_mm: f64) -> (f64, f64) {
    let v = clamp_speed(velocity as f64);
    match radius {
        i16::MIN | i16::MAX | 0 => (v, v),
        -1 => (v, -v),
        1 => (-v, v),
        r => {
            let r = (r as f64).clamp(-2000.0, 2000.0);
            let half = wheel_base_mm / 2.0;
            let (l, rr) = (v * (r - half) / r, v * (r + half) / r);
            let scale = (MAX_SPEED_MM_S as f64 / l.abs().max(rr.abs())).min(1.0);
            (l * scale, rr * scale)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use vmsr_runtime::create2::opcode::Command;
    use vmsr_runtime::create2::parser::StreamParser;

    /// A 4 m x 3 m room: free for x in 0.1..4.1, y in 0.1..3.1.
    fn room() -> Arc<Building> {
        Arc::new(Building::walled_room("room", 4.0, 3.0))
    }

    fn robot_at(x: f32, y: f32, heading: f32) -> EmulatedRobot {
        let pose = Arc::new(Mutex::new(Pose::default()));
        EmulatedRobot::new(
            room(),
            pose,
            Pose::new(x, y, heading),
            0.17,
            Geometry::default(),
        )
    }

    fn send(r: &mut EmulatedRobot, cmd: Command) -> Vec<u8> {
        let mut out = Vec::new();
        for b in cmd.encode().unwrap() {
            r.feed(b, &mut out);
        }
        out
    }

    fn sensor(r: &mut EmulatedRobot, id: u8) -> i32 {
        let out = send(r, Command::Sensors(id));
        let mut v = SensorValues::default();
        assert_eq!(v.decode(id, &out), Some(out.len()));
        v.get(id).unwrap()
    }

    #[test]
    fn off_until_start_then_modes() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        assert!(
            send(&mut r, Command::Sensors(35)).is_empty(),
            "Off answers nothing"
        );
        send(&mut r, Command::Safe);
        assert_eq!(r.mode(), OiMode::Off);
        send(&mut r, Command::Start);
        assert_eq!(sensor(&mut r, 35), 1);
        send(&mut r, Command::Safe);
        assert_eq!(sensor(&mut r, 35), 2);
        send(&mut r, Command::Full);
        assert_eq!(sensor(&mut r, 35), 3);
        send(&mut r, Command::Power);
        assert_eq!(sensor(&mut r, 35), 1);
        r.set_mode_off_by_one(true);
        assert_eq!(sensor(&mut r, 35), 2);
        let banner = send(&mut r, Command::Reset);
        assert!(banner.starts_with(b"bl-start\r\n") && banner.is_ascii());
        assert_eq!(r.mode(), OiMode::Off);
    }

    #[test]
    fn drive_is_ignored_in_passive_and_moves_in_safe() {
        let mut r = robot_at(1.0, 1.5, 0.0);
        let mut out = Vec::new();
        send(&mut r, Command::Start);
        send(&mut r, Command::drive_direct(200, 200).unwrap());
        r.advance(1.0, &mut out);
        assert_eq!(r.pose().x, 1.0);
        assert_eq!(r.counters().refused_commands, 1);
        send(&mut r, Command::Safe);
        send(&mut r, Command::drive_direct(200, 200).unwrap());
        r.advance(1.0, &mut out);
        assert!((r.pose().x - 1.2).abs() < 1e-3, "{:?}", r.pose());
        let counts = 200.0 / Geometry::default().mm_per_count;
        let (l, rr) = r.encoders();
        assert!(
            (l as f64 - counts).abs() <= 1.0 && l == rr,
            "{l} {rr} vs {counts}"
        );
        assert_eq!(sensor(&mut r, 19), 200);
        assert_eq!(sensor(&mut r, 19), 0, "distance restarts once read");
        assert!(out.is_empty(), "no stream asked for");
    }

    #[test]
    fn an_out_of_range_speed_is_clamped() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        send(&mut r, Command::Start);
        send(&mut r, Command::Full);
        let mut out = Vec::new();
        // Drive Direct right 700, left -600: encoded by hand, the encoder refuses it.
        for b in [145, 0x02, 0xBC, 0xFD, 0xA8] {
            r.feed(b, &mut out);
        }
        assert_eq!(r.wheel_speeds(), (-500.0, 500.0));
        assert_eq!(r.counters().invalid_commands, 0);
        // A song of no notes is still refused.
        for b in [140, 0, 0] {
            r.feed(b, &mut out);
        }
        assert_eq!(r.counters().invalid_commands, 1);
    }

    #[test]
    fn drive_radius_conversions() {
        let b = 235.0;
        assert_eq!(drive_to_wheels(300, i16::MIN, b), (300.0, 300.0));
        assert_eq!(drive_to_wheels(300, 0x7FFF, b), (300.0, 300.0));
        assert_eq!(drive_to_wheels(100, -1, b), (100.0, -100.0), "clockwise");
        assert_eq!(
            drive_to_wheels(100, 1, b),
            (-100.0, 100.0),
            "counter-clockwise"
        );
        let (l, r) = drive_to_wheels(200, 500, b);
        assert!(r > 200.0 && l < 200.0 && ((l + r) / 2.0 - 200.0).abs() < 1e-9);
        let (l, r) = drive_to_wheels(500, 200, b);
        assert!(
            r <= 500.0 && l > 0.0,
            "the outer wheel is held to the limit"
        );
    }

    #[test]
    fn a_spin_turns_in_place() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        send(&mut r, Command::Start);
        send(&mut r, Command::Full);
        // 100 mm/s each way on a 235 mm base: 0.851 rad/s counter-clockwise.
        send(
            &mut r,
            Command::Drive {
                velocity: 100,
                radius: 1,
            },
        );
        r.advance(1.0, &mut Vec::new());
        let p = r.pose();
        assert!((p.heading - 200.0 / 235.0).abs() < 1e-3, "{p:?}");
        assert!((p.x - 2.0).abs() < 1e-4 && (p.y - 1.5).abs() < 1e-4);
        assert_eq!(
            sensor(&mut r, 20),
            (200.0f64 / 235.0).to_degrees().round() as i32
        );
    }

    #[test]
    fn a_wall_stops_the_body_and_presses_the_bumper() {
        // Wall face at x = 4.1; the disc stops with its centre short of 3.93.
        let mut r = robot_at(3.5, 1.5, 0.0);
        send(&mut r, Command::Start);
        send(&mut r, Command::Safe);
        send(&mut r, Command::drive_direct(500, 500).unwrap());
        assert_eq!(sensor(&mut r, 7) & 0b11, 0);
        r.advance(2.0, &mut Vec::new());
        let x = r.pose().x;
        assert!(x < 4.1 - 0.17 && x > 4.1 - 0.17 - 0.002, "{x}");
        assert_eq!(sensor(&mut r, 7) & 0b11, 0b11, "a wall ahead presses both");
        assert_ne!(sensor(&mut r, 45), 0, "the light bumpers see it");
        let (l, _) = r.encoders();
        let travelled = l as f64 * Geometry::default().mm_per_count;
        assert!(
            (travelled - (x as f64 - 3.5) * 1000.0).abs() < 1.0,
            "encoders count only real travel"
        );
        // Backing off releases the bumper.
        send(&mut r, Command::drive_direct(-100, -100).unwrap());
        r.advance(0.2, &mut Vec::new());
        assert_eq!(sensor(&mut r, 7) & 0b11, 0);
    }

    #[test]
    fn a_wall_to_the_left_presses_the_left_bumper() {
        // Heading 45 degrees, close to the wall at y = 3.1: contact is on the left.
        let mut r = robot_at(2.0, 2.85, 0.0);
        send(&mut r, Command::Start);
        send(&mut r, Command::Full);
        send(
            &mut r,
            Command::Drive {
                velocity: 100,
                radius: 1,
            },
        );
        r.advance(
            std::f64::consts::FRAC_PI_4 / (200.0 / 235.0),
            &mut Vec::new(),
        );
        send(&mut r, Command::drive_direct(200, 200).unwrap());
        r.advance(2.0, &mut Vec::new());
        assert_eq!(sensor(&mut r, 7) & 0b11, 0b10);
    }

    #[test]
    fn a_cliff_in_safe_stops_and_drops_to_passive() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        send(&mut r, Command::Start);
        send(&mut r, Command::Safe);
        // Backing straight away from a cliff is allowed.
        send(&mut r, Command::drive_direct(-100, -100).unwrap());
        r.set_hazards(Hazards {
            cliff: [false, true, false, false],
            wheel_drop: [false; 2],
        });
        assert_eq!(r.mode(), OiMode::Safe);
        r.set_hazards(Hazards::default());
        send(&mut r, Command::drive_direct(100, 100).unwrap());
        r.set_hazards(Hazards {
            cliff: [false, true, false, false],
            wheel_drop: [false; 2],
        });
        assert_eq!(r.mode(), OiMode::Passive);
        assert_eq!(r.wheel_speeds(), (0.0, 0.0));
        assert_eq!(sensor(&mut r, 10), 1);
        send(&mut r, Command::drive_direct(100, 100).unwrap());
        assert_eq!(
            r.wheel_speeds(),
            (0.0, 0.0),
            "drives ignored until Safe again"
        );
        // Full has no safety.
        send(&mut r, Command::Full);
        send(&mut r, Command::drive_direct(100, 100).unwrap());
        r.advance(0.1, &mut Vec::new());
        assert_eq!(r.mode(), OiMode::Full);
        assert_eq!(r.wheel_speeds(), (100.0, 100.0));
    }

    #[test]
    fn stream_frames_every_15_ms_with_pause_and_stop() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        send(&mut r, Command::Start);
        let ids = [7, 35, 43, 44, 100];
        send(&mut r, Command::stream(&ids).unwrap());
        let mut out = Vec::new();
        r.advance(0.151, &mut out);
        let mut p = StreamParser::expecting(&ids);
        let mut n = 0;
        p.feed(&out, |v| {
            n += 1;
            assert_eq!(v.oi_mode(), Some(OiMode::Passive));
        });
        assert_eq!(n, 10, "{:?}", p.stats());
        assert_eq!(p.stats().bad_frames(), 0);
        out.clear();
        send(&mut r, Command::PauseStream(false));
        r.advance(0.1, &mut out);
        assert!(out.is_empty());
        send(&mut r, Command::PauseStream(true));
        r.advance(0.031, &mut out);
        assert!(!out.is_empty());
        out.clear();
        r.set_interframe_text(b"hello\r\n");
        r.advance(0.015, &mut out);
        assert!(out.starts_with(b"hello\r\n"));
        out.clear();
        send(&mut r, Command::Stop);
        r.advance(0.1, &mut out);
        assert!(out.is_empty() && r.mode() == OiMode::Off);
    }

    #[test]
    fn query_list_concatenates_raw_data() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        send(&mut r, Command::Start);
        let out = send(&mut r, Command::query_list(&[7, 22, 100, 35]).unwrap());
        assert_eq!(out.len(), 1 + 2 + 80 + 1);
        assert_eq!(out[out.len() - 1], 1);
        let mut v = SensorValues::default();
        v.decode(100, &out[3..]).unwrap();
        assert!(v.voltage_mv().unwrap() > 14_000);
        assert!(v.battery_charge_mah() < v.battery_capacity_mah());
    }

    #[test]
    fn encoders_wrap_as_i16() {
        let mut r = robot_at(2.0, 1.5, 0.0);
        r.encoders = (32_760, -32_760);
        send(&mut r, Command::Start);
        send(&mut r, Command::Full);
        send(&mut r, Command::drive_direct(100, -100).unwrap());
        r.advance(0.1, &mut Vec::new());
        let (l, rr) = r.encoders();
        assert!(l < 0 && rr > 0, "{l} {rr}");
    }
}
