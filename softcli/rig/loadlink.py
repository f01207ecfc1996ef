"""The load channel of the emulators: known loads (and obstacle places) from the serial rig to the
simulated robot behind `softcli emulate`.

On hardware the operator hangs the weights; over the emulators nobody does, so without this
channel every loaded protocol would run unloaded over serial. `softcli emulate both --load-link
FILE` creates FILE, and a rig-serial config with `load_link: FILE` makes `SerialRig.set_load`
(and `place_obstacle`) write to it instead of asking the operator. The emulator's backend reads it
whenever it measures (40 Hz) and applies it with `SimRig.set_load` / `place_obstacle`.

The file is a fixed-size memory map (as emulate.Link): a head of float64 fields, then a force
table. A seqlock keeps a reader from seeing a half-written record: the writer makes the sequence
number odd, writes, then makes it even; a reader copies and retries if the number was odd or
moved.

Loads are sent as what they are: kind, grams, direction, point (softcli.rig.base.Load). A profile
load (a callable, `Load.profile(t) -> (3,)` of the rig's clock) cannot cross a process boundary,
so the writer samples it: N_SAMPLES points DT_S apart (40.96 s) from the moment it is set, on the
shared CLOCK_MONOTONIC (both processes run on one machine), and resamples the next window when
three quarters of it have passed (`refresh`, called by the serial rig's keep-alive thread). The
reader interpolates linearly; past the end of the table the force is 0 (a writer that died
leaves no force behind). A 10 ms grid resolves the interaction protocol's ramps (0.2 of a
quarter of a stage: 0.4 s for an 8 s stage) to within 3 % of their amplitude.
"""
from __future__ import annotations

import mmap
import struct
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from .base import Load

__all__ = ["LoadLink", "N_SAMPLES", "DT_S"]

KINDS = ("none", "pulley", "pulley_point", "hanging", "profile")
N_SAMPLES = 4096
DT_S = 0.01
# seq, kind, grams, direction (3), point_m (3), profile t0 [monotonic s], dt, n, obstacle seq,
# obstacle centre x, y, radius, height [m]
_HEAD = "<17d"
_HEAD_SIZE = struct.calcsize(_HEAD)
SIZE = _HEAD_SIZE + N_SAMPLES * 3 * 8


class LoadLink:
    """One end of the channel. `create=True` (the emulator) starts it empty (no load)."""

    def __init__(self, path, create: bool = False):
        self.path = Path(path)
        if create or not self.path.exists() or self.path.stat().st_size != SIZE:
            if not create and not self.path.exists():
                raise InputError(f"load_link = {str(path)!r}: no such file; start `softcli emulate both "
                                 f"--load-link {path}` first (it creates the file)")
            self.path.write_bytes(bytes(SIZE))
        self._f = self.path.open("r+b")
        self._m = mmap.mmap(self._f.fileno(), SIZE)
        self._profile = None  # writer side: the profile being streamed, and its rig-clock offset
        self._head = list(struct.unpack_from(_HEAD, self._m, 0))
        self._head[0] = 0.0 if int(self._head[0]) % 2 else self._head[0]

    # ---- writer (the serial rig) -------------------------------------------------------------
    def set_load(self, load: Load | None, rig_t0: float = 0.0) -> None:
        """Send `load`; a profile is a function of the rig clock, whose zero is `rig_t0` (monotonic s)."""
        load = load or Load()
        if load.kind not in KINDS:
            raise InputError(f"load kind = {load.kind!r}: allowed {', '.join(KINDS)}")
        h = self._head
        h[1] = float(KINDS.index(load.kind))
        h[2] = float(load.grams)
        h[3:6] = [float(x) for x in load.direction]
        h[6:9] = [float(x) for x in load.point_m]
        table = None
        if load.kind == "profile":
            self._profile = (load.profile, float(rig_t0))
            h[9], h[10], h[11] = time.monotonic(), DT_S, float(N_SAMPLES)
            table = self._sample(h[9])
        else:
            self._profile = None
            h[9], h[10], h[11] = 0.0, DT_S, 0.0
        self._publish(table)

    def refresh(self, now: float | None = None) -> bool:
        """Resample a profile's next window once 3/4 of the present one have passed (True if it did)."""
        if self._profile is None:
            return False
        now = time.monotonic() if now is None else now
        if now < self._head[9] + 0.75 * N_SAMPLES * DT_S:
            return False
        self._head[9] = now
        self._publish(self._sample(now))
        return True

    def place_obstacle(self, centre_m, radius_m: float, height_m: float) -> None:
        h = self._head
        h[12] += 1.0
        h[13], h[14], h[15], h[16] = float(centre_m[0]), float(centre_m[1]), float(radius_m), float(height_m)
        self._publish(None)

    def _sample(self, t0_mono: float) -> np.ndarray:
        fn, rig_t0 = self._profile
        t_rig = t0_mono - rig_t0 + DT_S * np.arange(N_SAMPLES)
        return np.array([np.asarray(fn(t), float).reshape(3) for t in t_rig])

    def _publish(self, table) -> None:
        h = self._head
        seq = int(h[0])
        struct.pack_into("<d", self._m, 0, float(seq + 1))  # odd: being written
        if table is not None:
            self._m[_HEAD_SIZE:SIZE] = np.ascontiguousarray(table, dtype="<f8").tobytes()
        h[0] = float(seq + 2)
        struct.pack_into(_HEAD, self._m, 0, float(seq + 1), *h[1:])
        struct.pack_into("<d", self._m, 0, h[0])  # even: complete

    # ---- reader (the emulator's backend) -------------------------------------------------------
    def seq(self) -> float:
        """The record's sequence number (cheap: a reader polls it before copying a record)."""
        return struct.unpack_from("<d", self._m, 0)[0]

    def read(self):
        """(seq, head fields, force table or None): a consistent copy of the last record."""
        for _ in range(1000):
            seq = struct.unpack_from("<d", self._m, 0)[0]
            if int(seq) % 2:
                time.sleep(0.0001)
                continue
            head = struct.unpack_from(_HEAD, self._m, 0)
            n = int(head[11])
            table = (np.frombuffer(self._m[_HEAD_SIZE:_HEAD_SIZE + n * 24], dtype="<f8").reshape(n, 3).copy()
                     if head[1] == KINDS.index("profile") and n else None)
            if struct.unpack_from("<d", self._m, 0)[0] == seq:
                return seq, head, table
        raise RuntimeError(f"load link {self.path}: the writer never finished a record")

    @staticmethod
    def load_of(head, table, clock_t0: float) -> Load:
        """The Load a record describes; a profile as a function of a clock whose zero is `clock_t0`
        (monotonic s): the simulated rig's `_wall0` for its wall-clock time."""
        kind = KINDS[int(head[1])]
        if kind != "profile":
            return Load(kind, grams=head[2], direction=tuple(head[3:6]), point_m=tuple(head[6:9]))
        t0, dt = head[9], head[10]
        times = t0 + dt * np.arange(len(table))

        def profile(t):
            tm = clock_t0 + t
            return np.array([np.interp(tm, times, table[:, k], left=table[0, k], right=0.0) for k in range(3)])

        return Load("profile", profile=profile)

    @staticmethod
    def obstacle_of(head):
        """(seq, centre (x, y), radius, height) of the last placed obstacle; seq 0: none placed."""
        return int(head[12]), (head[13], head[14]), head[15], head[16]

    def close(self) -> None:
        try:
            self._m.close()
        finally:
            self._f.close()
