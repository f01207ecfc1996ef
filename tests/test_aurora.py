"""NDI Aurora: protocol facts, framing and parsing, the real client against the emulator over a
real pty (bring-up, sustained 40 Hz, TX = BX, faults), registration, and fuzzing of the parsers.

The protocol facts are checked against values published with NDI's ndicapi (INIT:E3A5, OKAYA896,
RESETBE6F) and against reply layouts written out here by hand from ndicapi's field offsets, not
from softcli's own formatters, so that a mistake shared by parser and emulator would still show.
Everything here runs against the emulator, not a real tracker.
"""
from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softcli.errors import DeviceLost, DeviceTimeout, InputError, ProtocolError, ToolMissing
from softcli.rig import ndi
from softcli.rig.aurora import AuroraClient, fit_registration
from softcli.rig.aurora_emulator import AuroraEmulator, serve_aurora

TX_POS_MM = 0.005 + 1e-9  # half the TX position resolution (0.01 mm)
TX_QUAT = 5e-5 + 1e-9  # half the TX quaternion resolution (1e-4)
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def circle_pose(t: float):
    """A tip circling 20 mm about (0, 0, -150) mm at 0.25 Hz while turning about z."""
    a = 2 * math.pi * 0.25 * t
    return (np.array([20 * math.cos(a), 20 * math.sin(a), -150.0]),
            np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)]))


@pytest.fixture
def aurora():
    server, emulator = serve_aurora(circle_pose)
    yield server, emulator
    server.close()


def client_for(server, **kw) -> AuroraClient:
    kw.setdefault("timeout_s", 0.3)
    return AuroraClient(server.path, **kw).open()


def assert_truthful(emulator, frames, tol_mm=TX_POS_MM, tol_q=TX_QUAT):
    """Every usable reading equals the emulated truth of its frame, to the reply's resolution."""
    for frame in frames:
        for r in frame.tools:
            if r.ok:
                p, q = circle_pose(emulator.frame_time(r.frame))
                assert np.max(np.abs(r.position_mm - p)) <= tol_mm
                assert np.max(np.abs(r.quaternion - q)) <= tol_q


def quat_matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


# ---- protocol facts and framing ----------------------------------------------------------------
def test_crc_facts_published_with_ndicapi():
    assert ndi.crc16(b"INIT:") == 0xE3A5
    assert ndi.frame_command("INIT:") == b"INIT:E3A5\r"
    assert ndi.crc16(b"OKAY") == 0xA896
    assert ndi.encode_reply("OKAY") == b"OKAYA896\r"
    assert ndi.check_reply(b"OKAYA896\r") == "OKAY"
    assert ndi.crc16(b"RESET") == 0xBE6F  # the reply to a serial break, RESETBE6F


def test_crc_is_crc16_arc_bit_by_bit():
    """The table matches the polynomial x^16+x^15+x^2+1 run bit by bit (reflected 0xA001, init 0)."""
    def slow(data):
        crc = 0
        for b in data:
            crc ^= b
            for _ in range(8):
                crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        return crc
    for data in (b"", b"TX:0001", b"PHSR:02", bytes(range(256))):
        assert ndi.crc16(data) == slow(data)


def test_command_framing_round_trip_and_crc_rule():
    assert ndi.frame_command("COMM:50000") == b"COMM:50000" + b"%04X" % ndi.crc16(b"COMM:50000") + b"\r"
    assert ndi.frame_command("TX 0001") == b"TX 0001\r"  # the space form carries no CRC
    assert ndi.comm_command(115200) == "COMM:50000" and ndi.comm_command(9600) == "COMM:00000"
    for cmd, parsed in (("PENA:0AD", ("PENA", "0AD")), ("INIT:", ("INIT", "")), ("TX 0801", ("TX", "0801"))):
        assert ndi.parse_command(ndi.frame_command(cmd)[:-1]) == parsed
    with pytest.raises(ndi.NDIError) as e:
        ndi.parse_command(b"INIT:0000")
    assert e.value.code == 0x04
    with pytest.raises(InputError):
        ndi.frame_command("init:")


def test_check_reply_errors():
    with pytest.raises(ProtocolError, match="CRC mismatch"):
        ndi.check_reply(b"OKAYA897\r")
    with pytest.raises(ProtocolError, match="CR"):
        ndi.check_reply(b"OKAYA896")
    with pytest.raises(ndi.NDIError) as e:
        ndi.check_reply(ndi.encode_reply("ERROR0C"))
    assert e.value.code == 0x0C and "invalid while in the current mode" in str(e.value)
    assert isinstance(e.value, ProtocolError)


# A TX:0001 reply written by hand from ndicapi's offsets: count, then per handle 2 hex handle,
# 4 x 6 quaternion (x1e-4), 3 x 7 position (x0.01 mm), 6 error (x1e-4), 8 hex port status,
# 8 hex frame, LF; a MISSING handle (out of volume: 0x40 | 0x31); then the 4-hex system status.
TX_LITERAL = ("02"
              "0A" "+07071+00000+00000+07071" "+001234-000567+015000" "+00123" "00000031" "0000002A" "\n"
              "0BMISSING" "00000071" "0000002A" "\n"
              "0000")


def test_parse_tx_literal_and_round_trip():
    frame = ndi.parse_tx(TX_LITERAL)
    a, b = frame.tools
    assert (a.handle, a.status, a.port_status, a.frame, a.out_of_volume) == (0x0A, "OK", 0x31, 42, False)
    np.testing.assert_allclose(a.quaternion, [0.7071, 0, 0, 0.7071], atol=1e-12)
    np.testing.assert_allclose(a.position_mm, [12.34, -5.67, 150.00], atol=1e-9)
    assert a.rms_mm == pytest.approx(0.0123) and a.ok
    assert (b.handle, b.status, b.position_mm, b.out_of_volume, b.ok) == (0x0B, "MISSING", None, True, False)
    assert frame.frame == 42 and frame.system_status == 0
    assert ndi.format_tx(frame) == TX_LITERAL
    assert ndi.parse_tx(ndi.check_reply(ndi.encode_reply(TX_LITERAL))).frame == 42


def test_parse_tx_disabled_and_unoccupied():
    frame = ndi.parse_tx("03" "0ADISABLED\n" "0BDISABLED" "00000000" "00000007\n" "0CUNOCCUPIED\n" "0001")
    assert [(t.handle, t.status) for t in frame.tools] == [(0x0A, "DISABLED"), (0x0B, "DISABLED")]
    assert frame.system_status == 1 and frame.tool(0x0C) is None
    with pytest.raises(ProtocolError, match="announced"):
        ndi.parse_tx("02" "0ADISABLED\n" "0000")


def bx_by_hand(records, system=0):
    """A BX:0001 reply packed here from ndiBXHelper's layout, independently of ndi.format_bx."""
    body = struct.pack("<B", len(records))
    for handle, code, floats, port, frame in records:
        body += struct.pack("<BB", handle, code)
        if code == 0x01:
            body += struct.pack("<8f", *floats)
        if code != 0x04:
            body += struct.pack("<II", port, frame)
    body += struct.pack("<H", system)
    header = b"\xc4\xa5" + struct.pack("<H", len(body))
    return header + struct.pack("<H", ndi.crc16(header)) + body + struct.pack("<H", ndi.crc16(body))


def test_parse_bx_literal_and_ndicapi_crc_rule():
    raw = bx_by_hand([(0x0A, 0x01, (0.5, 0.5, 0.5, 0.5, 12.25, -5.5, 150.0, 0.0125), 0x31, 42),
                      (0x0B, 0x02, None, 0x71, 42), (0x0C, 0x04, None, 0, 0)], system=0x0002)
    frame = ndi.parse_bx(raw)
    a, b, c = frame.tools
    np.testing.assert_array_equal(a.quaternion, [0.5] * 4)
    np.testing.assert_array_equal(a.position_mm, [12.25, -5.5, 150.0])
    assert (a.status, a.frame, b.status, b.out_of_volume, c.status) == ("OK", 42, "MISSING", True, "DISABLED")
    assert frame.system_status == 2 and frame.frame == 42
    assert ndi.format_bx(frame) == raw
    # ndicapi checks one CRC over everything but the last 2 bytes; with CRC-16/ARC that equals the
    # body CRC, because the header followed by its own CRC leaves the register at zero.
    assert ndi.crc16(raw[:-2]) == struct.unpack("<H", raw[-2:])[0]
    bad = raw[:-1] + bytes([raw[-1] ^ 1])
    with pytest.raises(ProtocolError, match="CRC"):
        ndi.parse_bx(bad)
    with pytest.raises(ndi.NDIError):
        ndi.parse_bx(ndi.encode_reply("ERROR0C"))


def test_parse_phsr():
    assert ndi.parse_phsr("020A0010B031") == [(0x0A, 0x001), (0x0B, 0x031)]
    assert ndi.parse_phsr("00") == []
    assert ndi.format_phsr([(0x0A, 0x001), (0x0B, 0x031)]) == "020A0010B031"
    with pytest.raises(ProtocolError):
        ndi.parse_phsr("020A001")


def test_serial_number_from_a_ver_reply():
    """NDI's VER reply carries the unit as "NDI S/N: P6-00041" (the line NDI wrappers read)."""
    text = "Aurora Control Unit\nNDI S/N: P6-00041\nFreeze Tag: AURORA Rev 008\n"
    assert ndi.parse_serial_number(text) == "P6-00041"
    assert ndi.parse_serial_number("Aurora Control Unit\nFreeze Tag: x\n") is None
    assert ndi.parse_serial_number("NDI S/N:   \n") is None


def test_out_of_volume_bit_is_0x40():
    """ndicapi: NDI_OUT_OF_VOLUME 0x40; 0x80 is 'partially in volume', a warning only."""
    assert ndi.tool_reading(1, "OK", [0, 0, 0], [1, 0, 0, 0], 0, 0x71, 1).out_of_volume
    assert not ndi.tool_reading(1, "OK", [0, 0, 0], [1, 0, 0, 0], 0, 0xB1, 1).out_of_volume


# ---- the client against the emulator over a pty ------------------------------------------------
def test_bring_up_sequence_and_close(aurora):
    server, emu = aurora
    client = client_for(server)
    assert list(emu.commands) == ["INIT:", "COMM:50000", "VER:4", "PHSR:01", "PHSR:02", "PINIT:0A",
                                  "PHSR:02", "PHSR:03", "PENA:0AD", "PHSR:04", "TSTART:"]
    assert emu.baud == 115200 and emu.tracking and client.handles == [0x0A]
    assert client.found_at == "9600 baud" and emu.garbled_bytes == 0  # a fresh tracker: first try
    assert client.serial_number == emu.serial_number
    assert client.command("BEEP:1") == "1"
    client.close()
    assert list(emu.commands)[-2:] == ["TSTOP:", "COMM:00000"] and emu.baud == 9600 and not emu.tracking
    client.close()  # twice is harmless


def test_init_answered_with_an_error_is_asked_again(aurora):
    server, emu = aurora
    emu.inject("error", code=0x15)  # the first INIT the tracker hears fails
    with client_for(server) as client:
        assert list(emu.commands).count("INIT:") == 2 and client.tracking


def test_sustained_rate_no_frame_twice_and_every_skip_counted(aurora):
    """At 40 Hz the client sees each frame once, in order. A polling client on a shared machine can
    be descheduled for longer than a frame (CI once lost 1 of 100): such a skip must be counted in
    frames_dropped, exactly, and stay rare; it must never pass unnoticed or repeat a frame."""
    server, emu = aurora
    with client_for(server) as client:
        first = client.next_frame()
        start, frames = time.monotonic(), []
        while time.monotonic() - start < 2.5:
            frames.append(client.next_frame())
        elapsed = time.monotonic() - start
        numbers = np.array([first.frame] + [f.frame for f in frames])
        steps = np.diff(numbers)
        tracker_rate = (numbers[-1] - numbers[0]) / elapsed
        print(f"\nAurora emulator over pty: {len(frames) / elapsed:.2f} frames/s received over "
              f"{len(frames)} frames, {client.frames_dropped} skipped")
        assert np.all(steps >= 1)  # never the same frame twice, never backwards
        assert client.frames_dropped == int(np.sum(steps - 1))  # every skip counted
        assert client.frames_dropped <= 0.05 * len(frames)
        assert 38.0 <= tracker_rate <= 42.0
        assert_truthful(emu, frames)

        start, polls = time.monotonic(), 0
        while time.monotonic() - start < 0.5:
            client.poll()
            polls += 1
        tx_rate = polls / (time.monotonic() - start)
        print(f"raw TX:0001 round trips: {tx_rate:.0f} /s ({1e3 / tx_rate:.2f} ms each)")
        assert tx_rate > 100  # the link is not throttled to the 40 Hz frame rate (a functional bound)


def test_tx_and_bx_give_the_same_pose(aurora):
    server, emu = aurora
    with client_for(server) as client:
        for _ in range(50):
            tx, bx = client.poll("tx"), client.poll("bx")
            if tx.frame == bx.frame:
                break
        a, b = tx.tools[0], bx.tools[0]
        assert tx.frame == bx.frame and a.ok and b.ok
        assert np.max(np.abs(a.position_mm - b.position_mm)) <= TX_POS_MM + 1e-4  # + float32
        assert np.max(np.abs(a.quaternion - b.quaternion)) <= TX_QUAT + 1e-6
        assert a.rms_mm == pytest.approx(b.rms_mm, abs=1e-4)
        assert_truthful(emu, [bx], tol_mm=1e-4, tol_q=1e-6)


def test_two_tools():
    server, emu = serve_aurora(circle_pose, handles=(0x0A, 0x0B))
    try:
        with client_for(server, mode="bx") as client:
            frame = client.next_frame()
            assert client.handles == [0x0A, 0x0B] and [t.handle for t in frame.tools] == [0x0A, 0x0B]
            assert all(t.ok for t in frame.tools)
    finally:
        server.close()


def test_tool_missing_mid_run_flags_then_raises(aurora):
    server, emu = aurora
    with client_for(server, max_missing_frames=20) as client:
        before = [client.next_frame() for _ in range(5)]
        emu.inject("missing", frames=3)  # a short dropout: flagged readings, no exception
        blip = [client.next_frame().tools[0] for _ in range(6)]
        assert [r.status for r in blip].count("MISSING") == 3 and blip[-1].ok
        flagged = blip[[r.status for r in blip].index("MISSING")]
        sample = client.sample(ndi.TrackingFrame((flagged,), 0), t=1.0)
        assert not sample.valid and sample.flags == "MISSING" and np.all(np.isnan(sample.position))

        emu.inject("missing")  # from now on
        seen = []
        with pytest.raises(ToolMissing, match="21 consecutive frames"):
            while True:
                seen.append(client.next_frame().tools[0])
        missing = seen[[r.status for r in seen].index("MISSING"):]
        assert len(missing) == 20 and all(r.status == "MISSING" and r.position_mm is None for r in missing)
        assert_truthful(emu, before)
        assert all(f.tools[0].ok for f in before)


def test_out_of_volume_reported_with_pose_but_flagged(aurora):
    server, emu = aurora
    with client_for(server, reply_option=0x0801, max_missing_frames=4) as client:
        client.next_frame()
        emu.inject("out_of_volume")
        seen = []
        with pytest.raises(ToolMissing, match="out of volume"):
            while True:
                seen.append(client.next_frame())
        oov = [f for f in seen if f.tools[0].out_of_volume]
        assert len(oov) == 4 and all(f.tools[0].status == "OK" and not f.tools[0].ok for f in oov)
        sample = client.sample(oov[0], t=0.0)
        assert not sample.valid and sample.flags == "out of volume" and np.all(np.isfinite(sample.position))


@pytest.mark.parametrize("mode", ["tx", "bx"])
def test_one_corrupted_crc_is_retried_a_burst_is_a_protocol_error(aurora, mode):
    server, emu = aurora
    tol = TX_POS_MM if mode == "tx" else 1e-4
    with client_for(server, mode=mode) as client:
        before = [client.next_frame() for _ in range(5)]
        sent = emu.commands_received
        emu.inject("corrupt_crc")
        after = client.next_frame()  # asked again: the run goes on
        assert after.tools[0].ok and client.retries == 1
        assert emu.commands_received - sent >= 2  # the tracker really was asked twice
        (t, what), = client.retry_log
        assert f"aurora on {server.path}" in what and "CRC" in what and t <= time.monotonic()
        assert_truthful(emu, before + [after], tol_mm=tol)
        emu.inject("corrupt_crc", replies=50)  # a burst: beyond the retries allowed in a row
        with pytest.raises(ProtocolError, match=f"aurora on {server.path}: .*CRC.*asked 3 times in a row"):
            client.next_frame()
        assert client.retries == 3  # 1 + the 2 a poll may use
        emu._corrupt_replies = 0
        assert client.next_frame().tools[0].ok  # the next exchange is clean again


def test_error_reply_is_a_protocol_error_with_code(aurora):
    server, emu = aurora
    with client_for(server) as client:
        client.next_frame()
        emu.inject("error", code=0x0C)
        with pytest.raises(ndi.NDIError) as e:
            client.next_frame()
        assert e.value.code == 0x0C and "ERROR0C" in str(e.value)
        with pytest.raises(ndi.NDIError) as e:
            client.command("FOO:")
        assert e.value.code == 0x01


def test_stalled_device_times_out(aurora):
    server, emu = aurora
    client = client_for(server, timeout_s=0.3)
    before = [client.next_frame() for _ in range(3)]
    emu.inject("stall")
    start = time.monotonic()
    with pytest.raises(DeviceTimeout, match=f"aurora on {server.path}: no complete reply"):
        client.next_frame()
    # the poll and its 2 retries, each waiting the timeout (plus slack for a loaded machine)
    assert 0.85 <= time.monotonic() - start <= 3.0 and client.retries == 2
    assert_truthful(emu, before)
    client.close()  # never raises; TSTOP times out once
    assert client._serial is None


@pytest.mark.parametrize("mode", ["tx", "bx"])
def test_vanished_port_is_device_lost(aurora, mode):
    server, emu = aurora
    client = client_for(server, mode=mode)
    before = [client.next_frame() for _ in range(3)]
    emu.inject("vanish")
    with pytest.raises(DeviceLost):
        for _ in range(3):
            client.next_frame()
    assert_truthful(emu, before, tol_mm=TX_POS_MM if mode == "tx" else 1e-4)
    start = time.monotonic()
    client.close()
    assert time.monotonic() - start < 1.0  # close() does not hang on a vanished port


def test_missing_port_is_device_lost():
    with pytest.raises(DeviceLost):
        AuroraClient("/dev/does-not-exist-aurora").open()


def test_emulator_answers_errors_like_a_tracker():
    out = []
    emu = AuroraEmulator(circle_pose).bind(out.append)

    def ask(line: bytes) -> str:
        emu.feed(line + b"\r")
        assert ndi.crc16(out[-1][:-5]) == int(out[-1][-5:-1], 16)
        return out[-1][:-5].decode()

    assert ask(b"TX 0001") == "ERROR10"  # before INIT
    assert ask(b"INIT:0000") == "ERROR04"  # wrong CRC
    assert ask(b"INIT:E3A5") == "OKAY" and out[-1] == b"OKAYA896\r"  # as docs/interfaces.md promises
    assert ask(b"TX 0001") == "ERROR0C"  # not tracking
    assert ask(b"FOO") == "ERROR01"
    assert ask(b"PENA 0AD") == "ERROR0E"  # not initialised
    assert ask(b"PINIT 0B") == "ERROR08"  # no such handle
    with pytest.raises(InputError):
        emu.inject("meteor")


# ---- registration ------------------------------------------------------------------------------
def random_transform(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.diag(r))
    if np.linalg.det(R) < 0:
        R[:, 0] *= -1
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, rng.uniform(-0.5, 0.5, 3)
    return T


def test_fit_registration_recovers_a_known_transform():
    rng = np.random.default_rng(7)
    T = random_transform(rng)
    base_m = rng.uniform(-0.1, 0.1, (6, 3))
    tracker_mm = (base_m - T[:3, 3]) @ T[:3, :3] * 1e3  # p_tracker = R^T (p_base - t)
    fit = fit_registration(tracker_mm, base_m)
    assert np.max(np.abs(fit.transform - T)) < 1e-9 and fit.rms_m < 1e-12
    noisy = fit_registration(tracker_mm + rng.normal(scale=0.1, size=tracker_mm.shape), base_m)
    print(f"\nregistration RMS with 0.1 mm noise: {noisy.rms_m * 1e3:.3f} mm")
    assert 1e-5 < noisy.rms_m < 3e-4
    with pytest.raises(InputError, match="collinear"):
        fit_registration([[0, 0, 0], [1, 1, 1], [2, 2, 2]], [[0, 0, 0], [1, 1, 1], [2, 2, 2]])


def test_to_base_applies_the_registration():
    rng = np.random.default_rng(3)
    T = random_transform(rng)
    client = AuroraClient("/dev/null", registration=T)  # not opened: to_base is pure
    q_tool = np.array([0.9, 0.1, -0.3, 0.3]) / np.linalg.norm([0.9, 0.1, -0.3, 0.3])
    reading = ndi.tool_reading(0x0A, "OK", [12.0, -40.0, 150.0], q_tool, 0.02, 0x31, 7)
    position, q = client.to_base(reading)
    np.testing.assert_allclose(position, T[:3, :3] @ np.array([0.012, -0.040, 0.150]) + T[:3, 3], atol=1e-15)
    np.testing.assert_allclose(quat_matrix(q), T[:3, :3] @ quat_matrix(q_tool), atol=1e-12)
    assert q[0] >= 0
    with pytest.raises(ToolMissing):
        client.to_base(ndi.tool_reading(0x0A, "MISSING", port_status=0x31, frame=8))
    with pytest.raises(InputError):
        AuroraClient("/dev/null", registration=np.diag([1.0, 1.0, -1.0, 1.0]))


# ---- fuzzing: parsers never raise anything but ProtocolError -----------------------------------
def assert_well_formed(frame):
    assert isinstance(frame.system_status, int) and 0 <= frame.system_status <= 0xFFFF
    for t in frame.tools:
        assert 0 <= t.handle <= 0xFF and t.status in ("OK", "MISSING", "DISABLED")
        assert 0 <= t.port_status < 2 ** 32 and 0 <= t.frame < 2 ** 32
        assert t.out_of_volume == bool(t.port_status & 0x40)
        if t.status == "OK":
            assert t.position_mm.shape == (3,) and np.all(np.isfinite(t.position_mm))
            assert t.quaternion.shape == (4,) and abs(np.linalg.norm(t.quaternion) - 1) <= 0.01
            assert math.isfinite(t.rms_mm)
        else:
            assert t.position_mm is None and t.quaternion is None


def parse_or_protocol_error(parser, data):
    try:
        result = parser(data)
    except ProtocolError:
        return None
    return result


TX_ALPHABET = "0123456789ABCDEF+-\nMISNGDABLEUOCPa \r\x00"
VALID_TX = ndi.format_tx(ndi.TrackingFrame((
    ndi.tool_reading(0x0A, "OK", [12.34, -5.67, 150.0], [0.5, 0.5, 0.5, 0.5], 0.0123, 0x31, 42),
    ndi.tool_reading(0x0B, "MISSING", port_status=0x71, frame=42),
    ndi.tool_reading(0x0C, "DISABLED")), 0))
VALID_BX = ndi.format_bx(ndi.parse_tx(VALID_TX))


def mutate(data, edits):
    data = bytearray(data)
    for position, value, op in edits:
        i = position % (len(data) + 1)
        if op == 0 and i < len(data):
            data[i] = value
        elif op == 1:
            data.insert(i, value)
        elif i < len(data):
            del data[i]
    return bytes(data)


EDITS = st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255), st.integers(0, 2)), min_size=1, max_size=6)


@FUZZ
@given(st.binary(max_size=200))
def test_fuzz_check_reply_random_bytes(raw):
    result = parse_or_protocol_error(ndi.check_reply, raw)
    assert result is None or isinstance(result, str)
    framed = parse_or_protocol_error(ndi.check_reply, raw + b"%04X\r" % ndi.crc16(raw))
    assert framed is None or framed == raw.decode("ascii")


@FUZZ
@given(st.one_of(st.text(alphabet=TX_ALPHABET, max_size=200), st.text(max_size=100)))
def test_fuzz_parse_tx_and_phsr_random_text(text):
    frame = parse_or_protocol_error(ndi.parse_tx, text)
    if frame is not None:
        assert_well_formed(frame)
    handles = parse_or_protocol_error(ndi.parse_phsr, text)
    assert handles is None or all(0 <= h <= 0xFF and 0 <= s <= 0xFFF for h, s in handles)


@FUZZ
@given(EDITS, st.booleans())
def test_fuzz_mutated_tx_replies(edits, fix_crc):
    body = mutate(VALID_TX.encode(), edits)
    raw = body + b"%04X\r" % ndi.crc16(body) if fix_crc else mutate(ndi.encode_reply(VALID_TX), edits)
    text = parse_or_protocol_error(ndi.check_reply, raw)
    frame = None if text is None else parse_or_protocol_error(ndi.parse_tx, text)
    if frame is not None:
        assert_well_formed(frame)


@FUZZ
@given(st.one_of(st.binary(max_size=200), st.binary(max_size=120).map(ndi.wrap_bx),
                 st.tuples(EDITS, st.booleans()).map(
                     lambda a: ndi.wrap_bx(mutate(ndi.split_bx(VALID_BX), a[0])) if a[1] else mutate(VALID_BX, a[0]))))
def test_fuzz_parse_bx(raw):
    frame = parse_or_protocol_error(ndi.parse_bx, raw)
    if frame is not None:
        assert_well_formed(frame)


# ---- memory: the emulator stays flat over a long run (issue 21, item 8) -------------------------
def test_emulator_retains_nothing_per_poll():
    """Many thousand polls straight through the handler (no pty): the emulator keeps a bounded
    command log and a bounded line buffer, and its allocations do not grow with the polls."""
    import gc
    import tracemalloc

    from softcli.rig.aurora_emulator import COMMAND_LOG, MAX_LINE

    now = [0.0]
    sink = []
    emu = AuroraEmulator(circle_pose, clock=lambda: now[0]).bind(lambda b: sink.append(len(b)))
    for cmd in ("INIT:", "PINIT:0A", "PENA:0AD", "TSTART:"):
        emu.feed(ndi.frame_command(cmd))
    tx, bx = ndi.frame_command("TX:0001"), ndi.frame_command("BX:0001")

    def polls(n):
        for i in range(n):
            now[0] += 1 / 40  # a new frame every poll: the pose is computed afresh each time
            emu.feed(tx if i % 2 else bx)
        sink.clear()

    polls(4 * COMMAND_LOG)  # warm: the log is full, every cache populated
    tracemalloc.start()
    try:
        polls(COMMAND_LOG + 50)  # the log's entries now all allocated while traced
        gc.collect()  # garbage not yet collected is not retained
        base = tracemalloc.take_snapshot()
        polls(1000)
        emu.feed(b"\x00" * (3 * MAX_LINE))  # a stream of noise without a CR
        gc.collect()
        # what the emulator's own lines allocated and still hold (ndi's pure formatters hold
        # nothing; their lines show only CPython's free lists refilling, a few KiB that do not
        # grow with the polls)
        grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(base, "filename")
                    if s.traceback[0].filename.endswith("aurora_emulator.py"))
    finally:
        tracemalloc.stop()
    assert emu.commands_received == 4 + 5 * COMMAND_LOG + 50 + 1000
    assert len(emu.commands) == COMMAND_LOG and list(emu.commands)[-1] == "TX:0001"
    assert len(emu._buffer) <= MAX_LINE and emu.garbled_bytes >= 2 * MAX_LINE
    lists = {k: len(v) for k, v in vars(emu).items() if isinstance(v, (list, dict, bytearray))}
    assert all(n <= 16 for k, n in lists.items() if k != "_buffer"), lists
    # keeping every command (as before issue 21) retains ~64 bytes a poll: 63 KiB here
    print(f"\nAurora emulator: {grown / 1024:.1f} KiB retained by its code over 1000 polls")
    assert grown < 4 * 1024
