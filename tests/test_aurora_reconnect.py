"""AuroraClient finds the tracker wherever the last session left it, and rides out transient faults
within its retry budget (issue 21, items 4 and 6), against the emulator over a real pty.

A host killed while tracking leaves the Aurora at the session's rate (115200) and in tracking mode:
the emulator models that (after COMM it hears only the new rate, until a break), so the old
bring-up (INIT at 9600, a break, INIT at 9600) fails here exactly as on the hardware. A pty carries
no serial break; where a test needs one, pyserial's send_break on the emulator's port is wired to
the emulator's serial_break(), which does what the tracker does on a break.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import serial

from softcli.errors import DeviceTimeout, InputError, ProtocolError
from softcli.rig import ndi
from softcli.rig.aurora import AuroraClient
from softcli.rig.aurora_emulator import serve_aurora


def still_pose(t: float):
    return np.array([5.0, -3.0, -150.0]), np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture
def aurora():
    server, emulator = serve_aurora(still_pose)
    yield server, emulator
    server.close()


@pytest.fixture
def wired_break(monkeypatch, aurora):
    """A break sent on the emulator's port reaches the emulator (a pty cannot carry one)."""
    server, emu = aurora
    original = serial.Serial.send_break

    def send_break(self, duration=0.25):
        original(self, duration)
        if self.port == server.path:
            emu.serial_break()

    monkeypatch.setattr(serial.Serial, "send_break", send_break)
    return server, emu


def open_client(server, **kw) -> AuroraClient:
    kw.setdefault("timeout_s", 0.3)
    return AuroraClient(server.path, **kw).open()


def killed(client: AuroraClient) -> None:
    """What SIGKILL does to the host's side: the port is closed, nothing is said to the tracker."""
    client._serial.close()
    client._serial = None


def assert_tracks(client, emu, n=3):
    frames = [client.next_frame() for _ in range(n)]
    for f in frames:
        r = f.tools[0]
        assert r.ok and np.max(np.abs(r.position_mm - still_pose(0)[0])) <= 0.005 + 1e-9
    assert len({f.frame for f in frames}) == n


# ---- reconnect ---------------------------------------------------------------------------------
def test_tracker_left_at_115200_by_a_killed_host_is_found_there(aurora):
    server, emu = aurora
    first = open_client(server)
    first.next_frame()
    killed(first)
    assert emu.baud == 115200 and emu.tracking  # as the dead session left it
    with open_client(server) as client:
        assert client.found_at == "115200 baud" and emu.breaks == 0
        assert emu.garbled_bytes == len(ndi.frame_command("INIT:"))  # the INIT at 9600 went unheard
        assert emu.tracking and client.tracking and emu.baud == 115200
        assert client.serial_number == emu.serial_number
        assert_tracks(client, emu)
    assert emu.baud == 9600  # a clean close leaves it at power-on rate for whoever comes next


def test_the_old_bring_up_at_9600_cannot_reach_a_tracker_left_at_115200(aurora):
    """The emulator holds the rate as the tracker does: what issue 21 reproduced."""
    server, emu = aurora
    killed(open_client(server))
    with serial.Serial(server.path, 9600, timeout=0.3) as s:
        s.write(ndi.frame_command("INIT:"))
        assert s.read(9) == b""  # noise to a tracker at 115200
        s.send_break(0.25)  # a pty passes no break: nothing resets it
        s.write(ndi.frame_command("INIT:"))
        assert s.read(9) == b""
    assert emu.baud == 115200 and emu.garbled_bytes >= 20


def test_a_command_cut_short_by_the_kill_does_not_stop_the_next_session(aurora):
    """SIGKILL mid-write leaves half a command in the tracker; our INIT completes it into an error
    (ERROR04, bad CRC), and the client asks again at that rate."""
    server, emu = aurora
    first = open_client(server)
    first._serial.write(b"TX:08")  # the rest never sent
    time.sleep(0.05)
    killed(first)
    with open_client(server) as client:
        assert client.found_at == "115200 baud"
        assert list(emu.commands).count("INIT:") == 2  # the first one answered ERROR04
        assert_tracks(client, emu)


def test_tracker_at_another_rate_is_reset_by_a_break(wired_break):
    server, emu = wired_break
    killed(open_client(server, baud=57600))  # another program left it at 57600
    assert emu.baud == 57600
    start = time.monotonic()
    with open_client(server, baud=115200) as client:
        assert client.found_at == "break" and emu.breaks == 1
        assert emu.baud == 115200 and client.serial_number == emu.serial_number
        assert_tracks(client, emu)
    assert time.monotonic() - start < 5.0  # two short probes, the break, RESET at once (no 7 s wait)


def test_no_tracker_at_any_rate_is_one_clear_timeout(aurora):
    server, emu = aurora
    killed(open_client(server, baud=57600))  # and no break reaches it (a pty)
    client = AuroraClient(server.path, timeout_s=0.3, reset_timeout_s=0.5)
    with pytest.raises(DeviceTimeout) as e:
        client.open()
    msg = str(e.value)
    assert msg.startswith(f"aurora on {server.path}: no tracker answered")
    assert "INIT at 9600 baud, INIT at 115200 baud, a serial break (no RESET)" in msg
    assert client._serial is None and emu.baud == 57600


def test_a_break_resets_from_any_rate_and_reset_reaches_only_a_9600_line(aurora):
    server, emu = aurora
    with serial.Serial(server.path, 9600, timeout=0.3) as s:
        s.write(ndi.frame_command("INIT:"))
        assert s.read(9) == b"OKAYA896\r"
        s.write(ndi.frame_command("COMM:50000"))
        assert s.read(9) == b"OKAYA896\r"
        s.baudrate = 115200
        s.reset_input_buffer()
        emu.serial_break()  # the host is still at 115200: RESET, sent at 9600, is framing errors
        heard = s.read(16)
        assert heard and set(heard) == {0} and b"\r" not in heard
        assert emu.baud == 9600 and not emu.initialised
        s.baudrate = 9600
        emu.serial_break()
        assert s.read_until(b"\r") == b"RESETBE6F\r"
        s.write(ndi.frame_command("INIT:"))
        assert s.read(9) == b"OKAYA896\r"


# ---- identity ----------------------------------------------------------------------------------
def test_serial_number_is_read_from_ver_and_is_the_units():
    server, emu = serve_aurora(still_pose, serial_number="A2-00917")
    try:
        with open_client(server) as client:
            assert client.serial_number == "A2-00917"
            text = client.command("VER:4")
        assert "NDI S/N: A2-00917" in text.splitlines()
        with pytest.raises(InputError):
            serve_aurora(still_pose, serial_number="has space")
    finally:
        server.close()


# ---- retries with limits -----------------------------------------------------------------------
def test_retry_budget_is_per_second(aurora):
    server, emu = aurora
    with open_client(server, retries_per_s=1.0) as client:
        client.next_frame()
        emu.inject("corrupt_crc")
        assert client.next_frame().tools[0].ok and client.retries == 1
        emu.inject("corrupt_crc")  # a second within the same second: beyond 1/s
        with pytest.raises(ProtocolError, match=f"aurora on {server.path}: .*CRC mismatch.*retry budget of 1/s spent"):
            client.next_frame()
        assert client.retries == 1 and "not retried" in client.retry_log[-1][1]
        time.sleep(1.1)  # the budget refills
        emu.inject("corrupt_crc")
        assert client.next_frame().tools[0].ok and client.retries == 2
        log = list(client.retry_log)
        assert [w.startswith("not retried") for _, w in log] == [False, True, False]
        assert [t for t, _ in log] == sorted(t for t, _ in log)


def test_no_budget_means_no_retry_and_bad_budgets_are_refused(aurora):
    server, emu = aurora
    with open_client(server, retries_per_s=0) as client:
        client.next_frame()
        emu.inject("corrupt_crc")
        with pytest.raises(ProtocolError, match="CRC"):
            client.next_frame()
        assert client.retries == 0
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(InputError, match="retries_per_s"):
            AuroraClient(server.path, retries_per_s=bad)


def test_an_error_reply_is_not_retried(aurora):
    server, emu = aurora
    with open_client(server) as client:
        client.next_frame()
        emu.inject("error", code=0x0C)
        with pytest.raises(ndi.NDIError, match=f"aurora on {server.path}: .*ERROR0C"):
            client.next_frame()
        assert client.retries == 0


def test_a_frame_number_stuck_once_is_waited_for_again():
    t0, frozen = time.monotonic(), {"at": None}

    def clock():
        return frozen["at"] if frozen["at"] is not None else time.monotonic() - t0

    server, emu = serve_aurora(still_pose, clock=clock)
    try:
        with open_client(server, timeout_s=0.3) as client:
            client.next_frame()
            frozen["at"] = clock()  # the tracker's frame counter stops...
            threading.Timer(0.45, frozen.update, kwargs={"at": None}).start()  # ...and resumes
            frame = client.next_frame()
            assert frame.tools[0].ok and client.retries == 1
            assert "frame number stuck" in client.retry_log[-1][1]
            frozen["at"] = clock()  # stuck for good: 1 + 2 waits, then the error
            with pytest.raises(DeviceTimeout, match=f"aurora on {server.path}: frame number stuck"):
                for _ in range(2):  # the frame it stopped at may still be new to the client
                    client.next_frame()
            frozen["at"] = None
    finally:
        server.close()
