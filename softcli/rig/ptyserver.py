"""Serve a pseudo-terminal: the device side of an emulated serial port.

The emulator owns the master end; a client opens the slave path (e.g. /dev/pts/7) with pyserial
exactly as it would open /dev/ttyACM0. Bytes the client writes reach `handler.feed(data)`; the
handler answers by calling `write(data)`. Faults are injected by the handler itself (dropping
replies, corrupting bytes) or by `close()` (the port vanishes).
"""
from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty

# termios speed constants -> baud (what a client's tcsetattr, e.g. pyserial's baudrate, left on the line)
_SPEEDS = {getattr(termios, f"B{b}"): b for b in (9600, 19200, 38400, 57600, 115200, 230400, 921600)
           if hasattr(termios, f"B{b}")}


class PtyServer:
    """One pty pair and a reader thread. `path` is what a client opens."""

    def __init__(self, handler, name: str = "emulator"):
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a plain byte pipe like a USB CDC port
        self.path = os.ttyname(self._slave)
        self.handler = handler
        self.name = name
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name=f"pty-{name}", daemon=True)
        # the device side's own stalls: the longest time between two turns of the serving loop
        # (a turn is at most the 50 ms select timeout plus the handler's work), and how many
        # exceeded STALL_S; a device that is late to read judges a silence it did not have
        self.max_turn_s, self.stalls = 0.0, 0

    def start(self) -> "PtyServer":
        self._thread.start()
        return self

    def write(self, data: bytes) -> None:
        with self._lock:
            if self.master is None:
                return
            view = memoryview(data)
            while view:
                try:
                    n = os.write(self.master, view)
                except OSError:
                    return
                view = view[n:]

    def line_baud(self) -> int | None:
        """The baud rate the client last set on its end (a pty shares one termios between its ends:
        the speed carries no bytes, but it tells whether both sides would agree on a real line).
        None where the speed is not a standard rate or the port is closed."""
        with self._lock:
            if self.master is None:
                return None
            try:
                return _SPEEDS.get(termios.tcgetattr(self.master)[5])
            except termios.error:
                return None

    STALL_S = 0.1

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last > self.max_turn_s:
                self.max_turn_s = now - last
            self.stalls += now - last > self.STALL_S
            last = now
            try:
                r, _, _ = select.select([self.master], [], [], 0.05)
            except (OSError, ValueError, TypeError):
                return
            if not r:
                tick = getattr(self.handler, "tick", None)
                if tick is not None:
                    tick()
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if data:
                self.handler.feed(data)

    def close(self) -> None:
        """Stop serving and close both ends: a client sees its port vanish."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)
        with self._lock:
            for fd in (self.master, self._slave):
                try:
                    if fd is not None:
                        os.close(fd)
                except OSError:
                    pass
            self.master = None
            self._slave = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()
