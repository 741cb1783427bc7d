//! The Create 2 emulator over a real pseudo-terminal, talked to as a client would: open the
//! path with `serialport`, write encoded commands, read raw bytes. Emulated time runs faster
//! than real time, and timing checks are loose (the machine is shared).

use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};
use vmsr_runtime::create2::packet::data_len;
use vmsr_runtime::create2::{Command, Geometry, SensorValues, StreamParser};
use vmsr_runtime::pose::Pose;
use vmsr_sim::emulator::{EmulatorHandle, EmulatorOptions};
use vmsr_sim::robot::read_pose;
use vmsr_sim::Building;

const SCALE: f64 = 4.0;

/// A 4 m x 3 m room: free for x in 0.1..4.1, y in 0.1..3.1.
fn room() -> Arc<Building> {
    Arc::new(Building::walled_room("room", 4.0, 3.0))
}

fn emulator(start: Pose, link: Option<&Path>) -> EmulatorHandle {
    let mut o = EmulatorOptions::new(start);
    o.time_scale = SCALE;
    o.seed = 7;
    o.link = link.map(Path::to_path_buf);
    EmulatorHandle::spawn(room(), o).expect("the emulator starts")
}

struct Client {
    port: TTYPort,
}

impl Client {
    fn open(path: &Path) -> Client {
        let port = serialport::new(path.to_string_lossy(), 115200)
            .timeout(Duration::from_millis(50))
            .open_native()
            .unwrap_or_else(|e| panic!("cannot open {}: {e}", path.display()));
        Client { port }
    }

    fn send(&mut self, cmd: Command) {
        self.port.write_all(&cmd.encode().unwrap()).unwrap();
    }

    /// Everything that arrives within `t`.
    fn read_for(&mut self, t: Duration) -> Vec<u8> {
        let end = Instant::now() + t;
        let mut out = Vec::new();
        let mut buf = [0u8; 1024];
        while Instant::now() < end {
            if let Ok(n) = self.port.read(&mut buf) {
                out.extend_from_slice(&buf[..n]);
            }
        }
        out
    }

    /// Exactly `n` bytes, or fewer if they do not come within 2 s.
    fn read_n(&mut self, n: usize) -> Vec<u8> {
        let end = Instant::now() + Duration::from_secs(2);
        let mut out = vec![0u8; n];
        let mut got = 0;
        while got < n && Instant::now() < end {
            if let Ok(k) = self.port.read(&mut out[got..]) {
                got += k;
            }
        }
        out.truncate(got);
        out
    }

    fn clear(&mut self) {
        let _ = self.port.clear(ClearBuffer::Input);
    }

    /// Sensors (142) of one id, decoded.
    fn sensors(&mut self, id: u8) -> SensorValues {
        let n = data_len(id).unwrap();
        self.send(Command::Sensors(id));
        let data = self.read_n(n);
        assert_eq!(data.len(), n, "packet {id}: {data:?}");
        let mut v = SensorValues::default();
        v.decode(id, &data).unwrap();
        v
    }

    fn sensor(&mut self, id: u8) -> i32 {
        self.sensors(id).get(id).unwrap()
    }

    fn mode(&mut self) -> i32 {
        self.sensor(35)
    }
}

fn wait_until(what: &str, mut ok: impl FnMut() -> bool) {
    let end = Instant::now() + Duration::from_secs(3);
    while !ok() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn start_safe(c: &mut Client) {
    c.send(Command::Start);
    c.send(Command::Safe);
    assert_eq!(c.mode(), 2);
}

#[test]
fn start_gives_passive_and_safe_gives_safe() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Sensors(35));
    assert!(
        c.read_for(Duration::from_millis(100)).is_empty(),
        "Off answers nothing"
    );
    c.send(Command::Start);
    assert_eq!(c.mode(), 1);
    c.send(Command::Safe);
    assert_eq!(c.mode(), 2);
    c.send(Command::Full);
    assert_eq!(c.mode(), 3);
    let v = c.sensors(100);
    assert!(v.voltage_mv().unwrap() > 12_000);
    assert!(v.battery_charge_mah().unwrap() <= v.battery_capacity_mah().unwrap());
    assert_eq!((v.left_encoder(), v.right_encoder()), (Some(0), Some(0)));
    emu.shutdown();
}

#[test]
fn drive_is_ignored_in_passive() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    assert_eq!(c.mode(), 1);
    c.send(Command::drive_direct(300, 300).unwrap());
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(read_pose(&emu.pose_handle()), Pose::new(2.0, 1.5, 0.0));
    assert_eq!(c.sensor(43), 0);
    let s = emu.stats();
    assert_eq!(s.wheel_speeds_mm_s, (0.0, 0.0));
    assert!(s.robot.refused_commands >= 1);
}

#[test]
fn drive_direct_in_safe_moves_forward_and_counts() {
    let emu = emulator(Pose::new(1.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    start_safe(&mut c);
    let t0 = emu.stats().emulated_s;
    c.send(Command::drive_direct(200, 200).unwrap());
    wait_until("wheels", || emu.stats().wheel_speeds_mm_s == (200.0, 200.0));
    let t1 = emu.stats().emulated_s;
    std::thread::sleep(Duration::from_millis(250));
    let t2 = emu.stats().emulated_s;
    c.send(Command::drive_direct(0, 0).unwrap());
    wait_until("stop", || emu.stats().wheel_speeds_mm_s == (0.0, 0.0));
    let t3 = emu.stats().emulated_s;
    let p = read_pose(&emu.pose_handle());
    let moved_mm = (p.x as f64 - 1.0) * 1000.0;
    // Driving lasted between t1 - t0 .. t3 - t0 bounds: loose, the clock is real time.
    let (lo, hi) = (200.0 * (t2 - t1), 200.0 * (t3 - t0));
    assert!(
        moved_mm > lo * 0.95 && moved_mm < hi * 1.05,
        "{moved_mm} mm, expected {lo}..{hi}"
    );
    assert!((p.y - 1.5).abs() < 1e-3 && p.heading.abs() < 1e-3, "{p:?}");
    let mm = Geometry::default().mm_per_count;
    let (l, r) = (c.sensor(43), c.sensor(44));
    assert!(
        (l as f64 * mm - moved_mm).abs() < 1.0,
        "left {l} counts vs {moved_mm} mm"
    );
    assert!((r - l).abs() <= 1, "{l} {r}");
    assert!(
        (c.sensor(19) as f64 - moved_mm).abs() < 1.5,
        "distance since last read"
    );
    assert_eq!(c.sensor(19), 0);
}

#[test]
fn a_spin_turns_the_pose() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    start_safe(&mut c);
    c.send(Command::Drive {
        velocity: 100,
        radius: -1,
    });
    std::thread::sleep(Duration::from_millis(150));
    c.send(Command::drive_direct(0, 0).unwrap());
    wait_until("stop", || emu.stats().wheel_speeds_mm_s == (0.0, 0.0));
    let p = read_pose(&emu.pose_handle());
    assert!(p.heading < -0.1, "clockwise is negative: {p:?}");
    assert!((p.x - 2.0).abs() < 1e-3 && (p.y - 1.5).abs() < 1e-3);
    let (l, r) = (c.sensor(43), c.sensor(44));
    assert!(l > 0 && r < 0 && (l + r).abs() <= 1, "{l} {r}");
    assert!(c.sensor(20) < 0);
}

#[test]
fn driving_into_a_wall_stops_short_and_bumps() {
    let emu = emulator(Pose::new(3.6, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    start_safe(&mut c);
    assert_eq!(c.sensor(7) & 0b11, 0);
    c.send(Command::drive_direct(500, 500).unwrap());
    // 0.33 m at 500 mm/s: 0.66 s emulated.
    wait_until("the wall", || emu.stats().robot.blocked_steps > 0);
    std::thread::sleep(Duration::from_millis(50));
    let x = read_pose(&emu.pose_handle()).x;
    // At most touching the wall (in f32, exactly touching is 3.9299998), at most 1 cm short.
    assert!(
        x <= 4.1 - 0.17 + 1e-5 && x > 4.1 - 0.17 - 0.01,
        "stopped at {x}"
    );
    assert_eq!(
        c.sensor(7) & 0b11,
        0b11,
        "front contact presses both bumpers"
    );
    assert_ne!(c.sensor(45), 0, "the light bumper sees the wall");
    let mm = Geometry::default().mm_per_count;
    let travelled = c.sensor(43) as f64 * mm;
    assert!(
        (travelled - (x as f64 - 3.6) * 1000.0).abs() < 1.0,
        "{travelled}"
    );
}

/// Collects `t` of stream and returns (frames, parser stats, emulated seconds elapsed).
fn stream_for(
    emu: &EmulatorHandle,
    c: &mut Client,
    ids: &[u8],
    t: Duration,
) -> (u64, vmsr_runtime::create2::ParserStats, f64) {
    let mut p = StreamParser::expecting(ids);
    let t0 = emu.stats().emulated_s;
    let bytes = c.read_for(t);
    let t1 = emu.stats().emulated_s;
    p.feed(&bytes, |_| {});
    (p.stats().frames, p.stats(), t1 - t0)
}

const IDS: [u8; 6] = [7, 35, 43, 44, 45, 58];

#[test]
fn stream_frames_every_15_ms_with_valid_checksums_and_pause() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::stream(&IDS).unwrap());
    c.read_for(Duration::from_millis(30));
    let (frames, stats, dt) = stream_for(&emu, &mut c, &IDS, Duration::from_millis(400));
    let expected = dt / 0.015;
    assert!(
        (frames as f64) > expected * 0.8 && (frames as f64) < expected * 1.2 + 2.0,
        "{frames} frames in {dt} s emulated ({stats:?})"
    );
    assert_eq!(stats.bad_frames(), 0);
    c.send(Command::PauseStream(false));
    c.read_for(Duration::from_millis(30));
    assert!(c.read_for(Duration::from_millis(150)).is_empty(), "paused");
    c.send(Command::PauseStream(true));
    let (frames, _, _) = stream_for(&emu, &mut c, &IDS, Duration::from_millis(150));
    assert!(frames > 10, "resumed: {frames}");
    c.send(Command::Stop);
    c.read_for(Duration::from_millis(30));
    assert!(
        c.read_for(Duration::from_millis(100)).is_empty(),
        "Stop ends the stream"
    );
    assert_eq!(emu.stats().mode, Some(vmsr_runtime::create2::OiMode::Off));
}

#[test]
fn query_list_answers_exactly_the_byte_counts() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::query_list(&[7, 100, 43, 44, 22, 6]).unwrap());
    let got = c.read_for(Duration::from_millis(200));
    assert_eq!(got.len(), 1 + 80 + 2 + 2 + 2 + 52);
    let mut v = SensorValues::default();
    v.decode(100, &got[1..]).unwrap();
    assert_eq!(v.oi_mode(), Some(vmsr_runtime::create2::OiMode::Passive));
}

#[test]
fn reset_prints_an_ascii_banner_and_goes_off() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::Reset);
    let banner = c.read_for(Duration::from_millis(200));
    assert!(banner.starts_with(b"bl-start\r\n"), "{banner:?}");
    assert!(banner.is_ascii() && banner.len() > 40);
    wait_until("Off", || {
        emu.stats().mode == Some(vmsr_runtime::create2::OiMode::Off)
    });
}

#[test]
fn corrupt_bytes_fail_checksums() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::stream(&IDS).unwrap());
    c.read_for(Duration::from_millis(30));
    emu.faults().set_corrupt_probability(0.02);
    let (frames, stats, _) = stream_for(&emu, &mut c, &IDS, Duration::from_millis(400));
    assert!(stats.bad_checksum > 0 || stats.bad_length > 0, "{stats:?}");
    assert!(frames > 0, "most frames still pass: {stats:?}");
    assert!(emu.stats().byte_faults.corrupted > 0);
}

#[test]
fn dropped_and_duplicated_bytes_break_frames() {
    for dup in [false, true] {
        let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
        let mut c = Client::open(&emu.path());
        c.send(Command::Start);
        c.send(Command::stream(&IDS).unwrap());
        c.read_for(Duration::from_millis(30));
        if dup {
            emu.faults().set_duplicate_probability(0.02);
        } else {
            emu.faults().set_drop_probability(0.02);
        }
        let (frames, stats, dt) = stream_for(&emu, &mut c, &IDS, Duration::from_millis(400));
        assert!(stats.bad_frames() > 0, "dup {dup}: {stats:?}");
        assert!(
            (frames as f64) < dt / 0.015,
            "dup {dup}: {frames} frames in {dt} s"
        );
        let f = emu.stats().byte_faults;
        assert!(if dup { f.duplicated > 0 } else { f.dropped > 0 }, "{f:?}");
    }
}

#[test]
fn ascii_text_between_frames_is_skipped_by_the_parser() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::stream(&IDS).unwrap());
    emu.faults()
        .set_text_between_frames(Some("battery-current-zero 252\r\n"));
    c.read_for(Duration::from_millis(30));
    let bytes = c.read_for(Duration::from_millis(200));
    let text = b"battery-current-zero 252\r\n";
    assert!(bytes.windows(text.len()).any(|w| w == text));
    let mut p = StreamParser::expecting(&IDS);
    p.feed(&bytes, |_| {});
    assert!(
        p.stats().frames > 5 && p.stats().skipped_bytes > 20,
        "{:?}",
        p.stats()
    );
}

#[test]
fn silence_stops_all_output() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::stream(&IDS).unwrap());
    assert!(!c.read_for(Duration::from_millis(50)).is_empty());
    emu.faults().set_silence(true);
    c.read_for(Duration::from_millis(30));
    assert!(c.read_for(Duration::from_millis(150)).is_empty());
    c.send(Command::Sensors(35));
    assert!(
        c.read_for(Duration::from_millis(50)).is_empty(),
        "not even replies"
    );
    emu.faults().set_silence(false);
    assert!(!c.read_for(Duration::from_millis(50)).is_empty());
    assert!(emu.stats().bytes_silenced > 0);
}

#[test]
fn forced_passive_and_mode_off_by_one() {
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), None);
    let mut c = Client::open(&emu.path());
    start_safe(&mut c);
    emu.faults().force_passive();
    wait_until("Passive", || {
        emu.stats().mode == Some(vmsr_runtime::create2::OiMode::Passive)
    });
    assert_eq!(c.mode(), 1);
    emu.faults().set_mode_off_by_one(true);
    std::thread::sleep(Duration::from_millis(10));
    assert_eq!(c.mode(), 2, "one too high");
}

#[test]
fn cliff_or_wheel_drop_in_safe_stops_and_drops_to_passive() {
    for wheel in [false, true] {
        let emu = emulator(Pose::new(1.0, 1.5, 0.0), None);
        let mut c = Client::open(&emu.path());
        start_safe(&mut c);
        c.send(Command::drive_direct(100, 100).unwrap());
        wait_until("wheels", || emu.stats().wheel_speeds_mm_s == (100.0, 100.0));
        if wheel {
            emu.faults().set_wheel_drops(true, false);
        } else {
            emu.faults().set_cliffs([false, false, true, false]);
        }
        wait_until("the stop", || emu.stats().wheel_speeds_mm_s == (0.0, 0.0));
        assert_eq!(c.mode(), 1);
        let enc = c.sensor(43);
        c.send(Command::drive_direct(100, 100).unwrap());
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(c.sensor(43), enc, "drives ignored until Safe again");
        let v = c.sensors(0);
        if wheel {
            assert_eq!(v.wheel_drop_left(), Some(true));
        } else {
            assert_eq!(v.cliffs(), Some([false, false, true, false]));
        }
    }
}

#[test]
fn hang_up_repoints_the_link_at_a_new_pty_that_works() {
    let dir = std::env::temp_dir().join(format!("vmsr-emu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("create2");
    let emu = emulator(Pose::new(2.0, 1.5, 0.0), Some(&link));
    assert_eq!(emu.path(), link);
    let before = std::fs::read_link(&link).unwrap();
    let mut c = Client::open(&link);
    c.send(Command::Start);
    assert_eq!(c.mode(), 1);
    emu.faults().hang_up();
    wait_until("the hang-up", || emu.stats().hang_ups == 1);
    let after = std::fs::read_link(&link).unwrap();
    assert_ne!(before, after);
    assert_eq!(after, emu.stats().pty);
    let mut buf = [0u8; 8];
    assert!(c.port.read(&mut buf).is_err(), "the old pty is gone");
    drop(c);
    let mut c = Client::open(&link);
    c.clear();
    assert_eq!(c.mode(), 1, "the robot kept its state");
    c.send(Command::Safe);
    assert_eq!(c.mode(), 2);
    emu.shutdown();
    assert!(
        std::fs::read_link(&link).is_err(),
        "shutdown removes the link"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_client_that_never_reads_cannot_stall_the_emulator() {
    let mut o = EmulatorOptions::new(Pose::new(2.0, 1.5, 0.0));
    o.time_scale = 20.0;
    let emu = EmulatorHandle::spawn(room(), o).unwrap();
    let mut c = Client::open(&emu.path());
    c.send(Command::Start);
    c.send(Command::stream(&[100, 100]).unwrap());
    // About 11 kB per emulated second, 220 kB per real second: the pty fills up.
    wait_until("a full pty", || emu.stats().bytes_unwritten > 0);
    let t0 = emu.stats().emulated_s;
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        emu.stats().emulated_s > t0 + 1.0,
        "the emulator kept running"
    );
    c.send(Command::PauseStream(false));
    wait_until("the pause", || {
        c.clear();
        std::thread::sleep(Duration::from_millis(20));
        c.read_for(Duration::from_millis(20)).is_empty()
    });
    assert_eq!(c.mode(), 1, "and still answers");
}
