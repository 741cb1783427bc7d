"""The Create 2 emulator (`vmsr create2 emulate`) against a client nobody here wrote: pycreate2.

pycreate2 0.8.0 (PyPI) drives the emulator through its own `Create2` class: start/safe, its
packet-100 sensor read and decoder (`get_sensors` -> `SensorPacketDecoder`), `drive_direct`,
and its own shutdown sequence (`__del__`: stop, LEDs, digit LEDs, Stop). pycreate2 has no
stream support and no checksum code, so stream frames are requested with its own command
writer (`SCI.write(148, ...)`), read with its own `SCI.read`, checked with the OI rule (every
byte of a frame, checksum included, sums to 0 mod 256), and each frame's 80 data bytes are
decoded with pycreate2's own `SensorPacketDecoder`.

Needs only pycreate2 and pyserial (no torch): run it from a small venv with
`pip install pycreate2==0.8.0 pytest numpy` (numpy for conftest).
"""

from __future__ import annotations

import gc
import subprocess
import time

import pytest

pycreate2 = pytest.importorskip("pycreate2", reason="pycreate2==0.8.0 is not installed (see tools/requirements.txt)")
serial = pytest.importorskip("serial", reason="pyserial is not installed")
from pycreate2.packets import SensorPacketDecoder  # noqa: E402

MM_PER_COUNT = 72.0 * 3.141592653589793 / 508.8


def _i16_diff(a: int, b: int) -> int:
    """Wrapping difference b - a of 16-bit counts (pycreate2 decodes encoders unsigned)."""
    return (b - a + 0x8000) % 0x10000 - 0x8000


@pytest.fixture
def emulator(tmp_path, vmsr_binary):
    if not vmsr_binary.is_file():
        pytest.skip(f"{vmsr_binary} does not exist: build it with `cargo build --release`")
    link = tmp_path / "create2"
    log = open(tmp_path / "emulator.log", "w")
    proc = subprocess.Popen(
        [str(vmsr_binary), "create2", "emulate", "--building", "test", "--link", str(link), "--seed", "1"],
        stdout=subprocess.PIPE,
        stderr=log,
        text=True,
    )
    try:
        lines = [proc.stdout.readline().split() for _ in range(2)]
        assert lines[0][0] == "pty" and lines[1] == ["link", str(link)], lines
        deadline = time.monotonic() + 5
        while not link.exists():
            assert time.monotonic() < deadline, f"{link} never appeared"
            time.sleep(0.01)
        yield link
    finally:
        proc.terminate()
        code = proc.wait(timeout=10)
        log.close()
    assert code == 0, (tmp_path / "emulator.log").read_text()
    assert not link.is_symlink(), "SIGTERM shuts the emulator down and removes its link"


def test_pycreate2_drives_the_emulator(emulator):
    bot = pycreate2.Create2(str(emulator))
    bot.sleep_timer = 0.1  # pycreate2 waits this long after each mode change

    # Sensors: packet 100 through pycreate2's own read and decoder.
    bot.start()
    s = bot.get_sensors()
    assert s.open_interface_mode == 1
    assert (s.encoder_counts_left, s.encoder_counts_right) == (0, 0)
    assert 12_000 < s.voltage < 20_000 and 0 < s.battery_charge <= s.battery_capacity
    assert not s.bumps_wheeldrops.bump_left and not s.cliff_front_left
    bot.safe()
    assert bot.get_sensors().open_interface_mode == 2

    # Drive straight: the requested velocities and the encoders follow.
    bot.drive_direct(200, 200)
    time.sleep(0.5)
    s = bot.get_sensors()
    assert (s.velocity_right, s.velocity_left) == (200, 200)
    bot.drive_direct(0, 0)
    time.sleep(0.1)
    s = bot.get_sensors()
    left, right = s.encoder_counts_left, s.encoder_counts_right
    expected = 200 * 0.5 / MM_PER_COUNT  # about 225 counts
    assert 0.6 * expected < left < 2.0 * expected, (left, expected)
    assert abs(left - right) <= 1
    assert (s.velocity_right, s.velocity_left) == (0, 0)

    # Spin clockwise (right wheel back): the right count goes down, the left one up.
    bot.drive_direct(-100, 100)
    time.sleep(0.3)
    bot.drive_direct(0, 0)
    time.sleep(0.1)
    s = bot.get_sensors()
    dl, dr = _i16_diff(left, s.encoder_counts_left), _i16_diff(right, s.encoder_counts_right)
    assert dl > 20 and dr < -20 and abs(dl + dr) <= 2, (dl, dr)  # remainders: one count each
    assert s.angle < 0, "clockwise is negative"

    # Stream of packet 100 via pycreate2's own command writer and reader.
    ser = bot.SCI.ser
    ser.reset_input_buffer()
    bot.SCI.write(148, (1, 100))
    frames = [bot.SCI.read(84) for _ in range(20)]
    bot.SCI.write(150, (0,))  # pause
    for f in frames:
        assert len(f) == 84 and f[0] == 19 and f[1] == 81 and f[2] == 100, list(f[:4])
        assert sum(f) % 256 == 0, "checksum"
        d = SensorPacketDecoder(f[3:83])
        assert d.open_interface_mode == 2
        assert (d.encoder_counts_left, d.encoder_counts_right) == (s.encoder_counts_left, s.encoder_counts_right)
        assert d.oi_stream_num_packets == 1
    time.sleep(0.05)
    ser.reset_input_buffer()
    time.sleep(0.1)
    assert ser.in_waiting == 0, "paused"

    # pycreate2's own shutdown: stop driving, LEDs off, digit LEDs (an opcode the emulator
    # does not know: its bytes are ignored), Stop (mode Off).
    del bot
    gc.collect()
    port = serial.Serial(str(emulator), 115200, timeout=0.3)
    port.write(bytes([142, 35]))
    assert port.read(1) == b"", "Off after pycreate2's Stop: sensors are not answered"
    port.write(bytes([128, 142, 35]))
    assert port.read(1) == b"\x01", "Start wakes it again"
    port.close()
