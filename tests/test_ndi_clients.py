"""The Aurora emulator driven by NDI clients that nobody here wrote: ndicapi (NDI's C library, as
the `ndicapy` module) and scikit-surgerynditracker's NDITracker.

`softcli emulate aurora` runs as a user runs it, in its own process (ndicapy's serial reads block
in C, so the emulator must not share this interpreter). The poses are checked against the
emulator's simulated robot at rest, which the solver core reproduces independently: the simulated
rig at zero pressure hangs to docs/model.md's z = 115.271 mm (plus the default sensor registration).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial

ndicapy = pytest.importorskip("ndicapy")
nditracker = pytest.importorskip("sksurgerynditracker.nditracker")

from softcli.rig import ndi  # noqa: E402
from softcli.rig.aurora_emulator import serve_aurora  # noqa: E402
from softcli.rig.emulate import stop_process

REPO = Path(__file__).resolve().parents[1]
FRAMES = 100


@pytest.fixture(scope="module")
def emulator_port(tmp_path_factory):
    """One `softcli emulate aurora` process for the module; yields its pty path."""
    link = tmp_path_factory.mktemp("link") / "link.bin"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "softcli", "emulate", "aurora", "--link", str(link)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), f"no port printed; stderr: {proc.stderr.read()[-2000:]}"
        yield path
    finally:
        stop_process(proc)


def _bring_up(path):
    """The bring-up an ndicapi user writes (ndicapi's own example): probe, open, INIT, COMM 115200."""
    assert ndicapy.ndiProbe(path) == ndicapy.NDI_OKAY
    dev = ndicapy.ndiOpen(path)
    assert dev
    assert ndicapy.ndiCommand(dev, "INIT:") == "OKAY"
    comm = f"COMM:{ndicapy.NDI_115200:d}{ndicapy.NDI_8N1:03d}{ndicapy.NDI_NOHANDSHAKE:d}"
    assert ndicapy.ndiCommand(dev, comm) == "OKAY"
    assert ndicapy.ndiGetError(dev) == ndicapy.NDI_OKAY
    return dev


def _ok(dev, cmd):
    reply = ndicapy.ndiCommand(dev, cmd)
    assert ndicapy.ndiGetError(dev) == ndicapy.NDI_OKAY, (cmd, ndicapy.ndiErrorString(ndicapy.ndiGetError(dev)))
    return reply


@pytest.mark.slow
def test_ndicapi_drives_the_emulator_through_tx_and_bx(emulator_port):
    dev = _bring_up(emulator_port)
    try:
        _ok(dev, "PHSR:02")
        assert ndicapy.ndiGetPHSRNumberOfHandles(dev) == 1
        handle = ndicapy.ndiGetPHSRHandle(dev, 0)
        assert _ok(dev, f"PINIT:{handle:02X}") == "OKAY"
        assert _ok(dev, f"PENA:{handle:02X}D") == "OKAY"
        _ok(dev, "PHSR:04")
        assert [ndicapy.ndiGetPHSRHandle(dev, i) for i in range(ndicapy.ndiGetPHSRNumberOfHandles(dev))] == [handle]
        assert _ok(dev, "TSTART:") == "OKAY"
        h = bytes([handle])
        poses = {}
        for kind, get_frame, get_transform in (("TX", ndicapy.ndiGetTXFrame, ndicapy.ndiGetTXTransform),
                                                ("BX", ndicapy.ndiGetBXFrame, ndicapy.ndiGetBXTransform)):
            frames, tips = [], []
            for _ in range(FRAMES):
                _ok(dev, f"{kind}:0801")
                t = get_transform(dev, h)
                assert t not in ("MISSING", "DISABLED"), f"{kind}: tool reported {t}"
                q, tip = np.array(t[0:4]), np.array(t[4:7])
                assert abs(np.linalg.norm(q) - 1) < 1e-4  # a unit quaternion, as a tracker sends
                frames.append(get_frame(dev, h))
                tips.append(tip)
                time.sleep(0.01)  # a client polls about as fast as the tracker measures (40 Hz)
            assert all(b >= a for a, b in zip(frames, frames[1:])), f"{kind} frame numbers went back"
            assert frames[-1] > frames[0], f"{kind}: the tracker's frame counter did not advance"
            poses[kind] = np.mean(tips, axis=0)
        # the robot at rest hangs ~115 mm below its base, whatever frame the tracker is in
        assert 110 < np.linalg.norm(poses["TX"]) < 125
        # TX (0.01 mm text) and BX (float32) report the same tip
        np.testing.assert_allclose(poses["TX"], poses["BX"], atol=0.5)
        assert _ok(dev, "TSTOP:") == "OKAY"
        # the unit's identity as ndicapi reads it (AuroraClient.serial_number comes from this line)
        assert "NDI S/N: " in ndicapy.ndiVER(dev, 4)
    finally:
        ndicapy.ndiClose(dev)


@pytest.mark.slow
def test_scikit_surgery_nditracker_reads_frames_from_the_emulator(emulator_port):
    # the emulator was left at 115200 by the previous test's COMM, as a real tracker would be:
    # NDITracker's probe must recover it (INIT at 9600 fails -> serial break / RESET) or we reset it
    _reset_to_9600(emulator_port)
    tracker = nditracker.NDITracker({"tracker type": "aurora", "serial port": emulator_port,
                                     "use quaternions": True})
    try:
        # it reads the firmware from VER's "Freeze Tag:" line: not "unknown"
        assert tracker._get_firmware_version().strip().startswith("AURORA Rev")
        tracker.start_tracking()
        frames = []
        for _ in range(FRAMES):
            frames.append(tracker.get_frame())
            time.sleep(0.01)
        tracker.stop_tracking()
    finally:
        tracker.close()
    handles = {tuple(f[0]) for f in frames}
    assert len(handles) == 1
    numbers = [f[2][0] for f in frames]
    assert all(b >= a for a, b in zip(numbers, numbers[1:])) and numbers[-1] > numbers[0]
    tracking = np.array([f[3][0].ravel() for f in frames])  # qw qx qy qz x y z
    assert np.all(np.isfinite(tracking))
    np.testing.assert_allclose(np.linalg.norm(tracking[:, :4], axis=1), 1.0, atol=1e-4)
    assert 110 < np.linalg.norm(tracking[:, 4:].mean(axis=0)) < 125


def _reset_to_9600(path):
    """RESET (the emulator's documented stand-in for a serial break) at whatever rate it is at."""
    for baud in (115200, 9600):
        with serial.Serial(path, baud, timeout=0.3) as s:
            s.reset_input_buffer()
            s.write(ndi.frame_command("RESET:"))
            if s.read(10).startswith(b"RESET"):
                return
    raise AssertionError("the emulator answered RESET at neither 115200 nor 9600 baud")


def test_after_comm_the_emulator_hears_only_the_new_rate():
    srv, emu = serve_aurora(lambda t: (np.array([0.0, 0.0, 115.0]), np.array([1.0, 0.0, 0.0, 0.0])))
    try:
        with serial.Serial(srv.path, 9600, timeout=0.3) as s:
            s.write(ndi.frame_command("INIT:"))
            assert s.read(9) == b"OKAYA896\r"
            s.write(ndi.frame_command("COMM:50000"))
            assert s.read(9) == b"OKAYA896\r"  # answered at the old rate
            s.write(ndi.frame_command("BEEP:1"))
            assert s.read(6) == b""  # at 9600 it is noise to a tracker now at 115200
            assert emu.garbled_bytes > 0
            s.baudrate = 115200
            s.write(ndi.frame_command("BEEP:1"))
            assert ndi.check_reply(s.read_until(b"\r")) == "1"
            s.write(ndi.frame_command("RESET:"))
            assert s.read_until(b"\r") == b"RESETBE6F\r"
            s.baudrate = 9600  # power-on rate again
            s.write(ndi.frame_command("INIT:"))
            assert s.read(9) == b"OKAYA896\r"
    finally:
        srv.close()


def test_ver_reply_carries_a_freeze_tag():
    srv, emu = serve_aurora(lambda t: (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])))
    try:
        with serial.Serial(srv.path, 9600, timeout=0.5) as s:
            s.write(ndi.frame_command("VER:0"))
            text = ndi.check_reply(s.read_until(b"\r"))
    finally:
        srv.close()
    tags = [line.split(":", 1)[1] for line in text.split("\n") if line.startswith("Freeze Tag:")]
    assert tags == [emu.freeze_tag]
