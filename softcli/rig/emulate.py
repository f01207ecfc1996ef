"""`softcli emulate aurora|teensy|both`: device emulators backed by the simulated rig.

One SimRig, following the wall clock, stands behind both devices: the Teensy emulator drives
its pressures, the Aurora emulator reports its tip in the tracker frame (the inverse of the
registration in configs/rig-serial.yaml). Run as two processes (`emulate aurora`, `emulate
teensy`), the two share the commands through a small memory-mapped link file, so each process
simulates the same robot under the same command stream; `emulate both` serves both ports from
one process.

With `--load-link FILE` (softcli.rig.loadlink) the known loads and obstacle places a serial run's
plan sets reach the simulated robot: the serial rig writes them there instead of asking an
operator, and the backend applies them before each measurement.
"""
from __future__ import annotations

import json
import mmap
import os
import signal
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np

from ..geometry import quat_to_rot, rot_to_quat

LINK_SLOTS = 16
_FMT = f"<d{LINK_SLOTS}d"  # sequence number, then the commanded pressures [bar] (NaN: vented)


class Link:
    """A file both emulator processes map: the latest pressure command, with a sequence number."""

    def __init__(self, path: Path):
        self.path = Path(path)
        size = struct.calcsize(_FMT)
        if not self.path.exists() or self.path.stat().st_size != size:
            self.path.write_bytes(struct.pack(_FMT, 0.0, *([0.0] * LINK_SLOTS)))
        self._f = self.path.open("r+b")
        self._m = mmap.mmap(self._f.fileno(), size)

    def write(self, pressures_bar) -> None:
        seq = struct.unpack_from("<d", self._m, 0)[0] + 1
        vals = list(np.asarray(pressures_bar, float)) + [0.0] * (LINK_SLOTS - len(pressures_bar))
        struct.pack_into(_FMT, self._m, 0, seq, *vals[:LINK_SLOTS])

    def read(self, groups: int):
        vals = struct.unpack_from(_FMT, self._m, 0)
        return vals[0], np.array(vals[1:1 + groups])

    def close(self) -> None:
        self._m.close()
        self._f.close()


class SimBackend:
    """Thread-safe face of a wall-clock SimRig for both emulators (sink and pose source)."""

    def __init__(self, sim, registration=None, link: Link | None = None, follow_link: bool = False,
                 load_link=None):
        self.sim = sim
        self.load_link = load_link  # a loadlink.LoadLink (reader end), or None
        self._load_seq = -1.0
        self._obstacle_seq = 0
        self.lock = threading.Lock()
        T = np.eye(4) if registration is None else np.asarray(registration, float)
        self.T_inv = np.linalg.inv(T)  # base -> tracker
        self.link = link
        self.follow_link = follow_link
        self._seq = -1.0

    # Teensy sink
    def set_pressures_bar(self, p) -> None:
        with self.lock:
            self.sim.set_pressures(np.clip(np.asarray(p, float), 0, self.sim.pressure_max_bar))
        if self.link is not None:
            self.link.write(p)

    def measured_pressures_bar(self):
        self._pull()
        with self.lock:
            return self.sim.measured_pressures().tolist()

    def vent(self) -> None:
        with self.lock:
            self.sim.vent()
        if self.link is not None:
            self.link.write(np.zeros(self.sim.n_groups))

    def _pull_loads(self) -> None:
        """Apply what the serial rig last wrote to the load link (once per record)."""
        if self.load_link is None or self.load_link.seq() == self._load_seq:
            return
        seq, head, table = self.load_link.read()
        if seq == self._load_seq:
            return
        self._load_seq = seq
        with self.lock:
            self.sim.set_load(self.load_link.load_of(head, table, self.sim._wall0))
            obs_seq, centre, radius, height = self.load_link.obstacle_of(head)
            if obs_seq != self._obstacle_seq:
                self._obstacle_seq = obs_seq
                self.sim.place_obstacle(centre, radius, height)

    def _pull(self) -> None:
        self._pull_loads()
        if self.follow_link and self.link is not None:
            seq, p = self.link.read(self.sim.n_groups)
            if seq != self._seq:
                self._seq = seq
                with self.lock:
                    self.sim.set_pressures(np.clip(p, 0, self.sim.pressure_max_bar))

    # Aurora pose source: tracker frame, millimetres
    def pose(self, t: float):
        self._pull()
        with self.lock:
            s = self.sim.latest()
        if not s.valid:
            return None
        p = self.T_inv[:3, :3] @ s.position + self.T_inv[:3, 3]
        R = self.T_inv[:3, :3] @ quat_to_rot(s.quaternion)
        return p * 1e3, rot_to_quat(R)


def make_backend(rig_sim_config=None, rig_serial_config=None, seed=None, link_path=None, follow_link=False,
                 load_link_path=None):
    from ..config import load_rig_serial_config, load_rig_sim_config
    from .loadlink import LoadLink
    from .sim import SimRig

    sim = SimRig(load_rig_sim_config(rig_sim_config), seed=seed, clock="wall").open()
    reg = load_rig_serial_config(rig_serial_config).registration
    link = Link(link_path) if link_path else None
    load_link = LoadLink(load_link_path, create=True) if load_link_path else None
    return SimBackend(sim, reg, link, follow_link, load_link)


def serve(which: str, backend: SimBackend, out=sys.stdout, **teensy_kw) -> list:
    """Start the emulators; print each pty path on its own line (flushed); return the servers.
    `teensy_kw` go to the Teensy emulator (firmware=, serial_number=, monitor=)."""
    from .aurora_emulator import serve_aurora
    from .teensy_emulator import serve_teensy

    from .serial_rig import freeze_heap

    freeze_heap()  # the emulators answer in real time too: no collection over the warm kernels' objects
    servers = []
    if which in ("aurora", "both"):
        srv, _ = serve_aurora(backend.pose)
        servers.append(srv)
        print(srv.path, file=out, flush=True)
    if which in ("teensy", "both"):
        srv, _ = serve_teensy(backend, groups=backend.sim.n_groups, pmax_bar=backend.sim.pressure_max_bar, **teensy_kw)
        servers.append(srv)
        print(srv.path, file=out, flush=True)
    return servers


def run_forever(servers) -> None:
    """Serve until SIGINT or SIGTERM, then close the ports."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        while not stop.is_set():
            stop.wait(0.2)
    finally:
        for s in servers:
            s.close()
        print(json.dumps(emulator_report(servers)), file=sys.stderr, flush=True)


def emulator_report(servers) -> dict:
    """What the devices saw, as the emulators' last line on stderr (softcli soak reads it): the
    Teensy's valid commands and vents (all, and by its watchdog), and this process's memory."""
    out = {"loop_turn_max_s": {s.name: round(s.max_turn_s, 4) for s in servers if hasattr(s, "max_turn_s")},
           "loop_stalls": {s.name: s.stalls for s in servers if hasattr(s, "stalls")}}
    for s in servers:
        h = getattr(s, "handler", None)
        if hasattr(h, "watchdog_vents"):
            out.update(teensy_commands=h.commands, vents=h.vent_count, watchdog_vents=h.watchdog_vents)
    out["rss_kb"] = rss_kb()
    return out


def stop_process(proc, timeout_s: float = 10.0) -> None:
    """End an emulator child process: SIGTERM (it closes its ports and reports), then SIGKILL if it
    has not exited within timeout_s. Nothing happens to a process that has already exited."""
    import subprocess

    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def rss_kb(pid: int | str = "self") -> float | None:
    """Resident memory of a process [kB] from /proc (None where there is no /proc or no process)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1])
    except OSError:
        return None
    return None


def default_link_path() -> Path:
    return Path(os.environ.get("TMPDIR", "/tmp")) / f"softcli-emulator-link-{os.getuid()}"
