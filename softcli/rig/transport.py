"""The seam below the serial clients: a byte link to a device, and a recorded one that replays a protocol.

The Teensy and Aurora clients (rig/teensy.py, rig/aurora.py) speak to a `Transport`, not to pyserial:

- `Transport` (a Protocol): write(data), read(n), read_until(terminator, size), the read `timeout`
  [s] (get and set), `baudrate` (get and set), `in_waiting`, reset_input() (drop unread input),
  send_break(duration_s), close();
- `SerialTransport`: pyserial underneath, the clients' default. Every call is pyserial's own, and its
  exceptions (SerialException, SerialTimeoutException, OSError, termios.error) pass through unchanged,
  so the clients map them to softcli's errors exactly as they did on a bare `serial.Serial`. One
  call is not: read_until reads what is waiting in one go, where pyserial's reads one byte per call.
  Each of those calls gives up the GIL, and a thread reading while another computes waits for it
  again after every byte (Python's "convoy effect", ~5 ms a time): a 30-byte Teensy reply then took
  longer than its 0.2 s timeout, and the keep-alive thread failed while the main thread was busy;
- `RecordedTransport`: replays expected exchanges, as pymeasure's `expected_protocol` does. Each
  exchange is (what the host must write, what the device answers): a write that is not the next
  expected one fails at once (AssertionError naming the exchange, both byte strings), the reply is
  then what the reads return, and `None` as a reply is a device that says nothing (a read returns
  what is there, possibly b"", as pyserial does when its timeout runs out; no time passes). A serial
  break is the exchange (BREAK, reply). `assert_done()` checks that every exchange took place.

        link = RecordedTransport([(b"ID?*32\\n", b"ID softcli-teensy 1.0.0 groups=3 pmax_bar=2.00*60\\n"),
                                  (b"WDT 500*52\\n", b"OK*04\\n"), (b"VENT*09\\n", b"OK*04\\n")])
        TeensyClient("recorded", [2, 2, 2], transport=link).open()

The clients take `transport=` (an open Transport, used for every open) and otherwise open a
SerialTransport on their port with the settings they always used.
"""
from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

import serial

__all__ = ["Transport", "SerialTransport", "RecordedTransport", "BREAK"]

BREAK = object()  # an exchange's "write" that stands for a serial break (send_break)


@runtime_checkable
class Transport(Protocol):
    """A byte link to one device (see the module docstring)."""

    timeout: float | None
    baudrate: int

    @property
    def in_waiting(self) -> int: ...

    def write(self, data: bytes) -> int | None: ...

    def read(self, size: int = 1) -> bytes: ...

    def read_until(self, terminator: bytes = b"\n", size: int | None = None) -> bytes: ...

    def reset_input(self) -> None: ...

    def send_break(self, duration: float = 0.25) -> None: ...

    def close(self) -> None: ...


class SerialTransport:
    """A Transport over a pyserial port: each call is the port's own (its exceptions unchanged)."""

    def __init__(self, port: serial.Serial):
        self.port = port
        self._rest = bytearray()  # read past a terminator by read_until, returned first by the next read

    @classmethod
    def open(cls, url: str, baudrate: int, **settings) -> "SerialTransport":
        """serial.Serial(url, baudrate, **settings), opened (its exceptions unchanged)."""
        return cls(serial.Serial(url, baudrate, **settings))

    @property
    def timeout(self):
        return self.port.timeout

    @timeout.setter
    def timeout(self, seconds) -> None:
        self.port.timeout = seconds

    @property
    def baudrate(self) -> int:
        return self.port.baudrate

    @baudrate.setter
    def baudrate(self, baud: int) -> None:
        self.port.baudrate = baud

    @property
    def in_waiting(self) -> int:
        return len(self._rest) + self.port.in_waiting

    def write(self, data: bytes):
        return self.port.write(data)

    def read(self, size: int = 1) -> bytes:
        if not self._rest:
            return self.port.read(size)
        out = bytes(self._rest[:size])
        del self._rest[:size]
        return out if len(out) == size else out + self.port.read(size - len(out))

    def read_until(self, terminator: bytes = b"\n", size: int | None = None) -> bytes:
        """Bytes up to and including `terminator` (or `size` bytes), within the port's timeout
        overall, as pyserial's read_until; read in chunks of what is waiting (see the module
        docstring). Bytes read past the terminator are kept for the next read; a byte that
        arrives as the timeout ends may extend the wait by up to one more timeout."""
        timeout = self.port.timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        buf, first = self._rest, True
        while True:
            end = buf.find(terminator)
            n = len(buf) if end < 0 else end + len(terminator)
            if size is not None:
                n = min(n, size)
            if end >= 0 or (size is not None and n >= size):
                break
            if deadline is not None and not first and time.monotonic() >= deadline:
                break  # (one read at least: timeout 0 returns what is waiting, as pyserial's)
            first = False
            # what is waiting, or else block for one byte (the port's own timeout: changing it
            # would reconfigure the port, so a device that trickles may take up to twice as long)
            buf += self.port.read(self.port.in_waiting or 1)
        out = bytes(buf[:n])
        del buf[:n]
        return out

    def reset_input(self) -> None:
        self._rest.clear()
        self.port.reset_input_buffer()

    def send_break(self, duration: float = 0.25) -> None:
        self.port.send_break(duration)

    def close(self) -> None:
        self.port.close()


class RecordedTransport:
    """A Transport that replays expected exchanges [(host writes, device answers), ...]. A reply of
    None is no answer; write BREAK for a serial break. Reads never wait: what the last reply left
    unread is returned (b"" when nothing is left, as a pyserial read whose timeout ran out)."""

    def __init__(self, exchanges, baudrate: int = 9600, timeout: float | None = 0.2):
        self.exchanges = [(w, r) for w, r in exchanges]
        self.done = 0  # exchanges that took place
        self.baudrate, self.timeout = baudrate, timeout
        self.bauds: list[int] = []  # every rate the host set, in order
        self.written: list[bytes] = []  # every write, in order
        self.closed = False
        self._unread = bytearray()
        self._pending = bytearray()  # bytes written but not yet a whole expected write

    def __setattr__(self, name, value):
        if name == "baudrate" and "bauds" in self.__dict__:
            self.bauds.append(value)
        object.__setattr__(self, name, value)

    @property
    def in_waiting(self) -> int:
        return len(self._unread)

    def _expect(self, what, shown: str) -> None:
        if self.closed:
            raise serial.SerialException("recorded transport: port closed")
        if self.done >= len(self.exchanges):
            raise AssertionError(f"recorded transport: {shown} after the last of {len(self.exchanges)} exchanges")
        expected, reply = self.exchanges[self.done]
        if expected is not what and expected != what:
            want = "a serial break" if expected is BREAK else repr(expected)
            raise AssertionError(f"recorded transport, exchange {self.done + 1}: expected {want}, got {shown}")
        self.done += 1
        if reply is not None:
            self._unread += reply

    def write(self, data: bytes) -> int:
        data = bytes(data)
        self.written.append(data)
        self._pending += data
        expected = self.exchanges[self.done][0] if self.done < len(self.exchanges) else None
        if isinstance(expected, bytes) and len(self._pending) < len(expected) and expected.startswith(self._pending):
            return len(data)  # part of the expected write: the rest is to come
        pending, self._pending = bytes(self._pending), bytearray()
        self._expect(pending, repr(pending))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        if self.closed:
            raise serial.SerialException("recorded transport: port closed")
        out = bytes(self._unread[:size])
        del self._unread[:size]
        return out

    def read_until(self, terminator: bytes = b"\n", size: int | None = None) -> bytes:
        if self.closed:
            raise serial.SerialException("recorded transport: port closed")
        end = self._unread.find(terminator)
        n = len(self._unread) if end < 0 else end + len(terminator)
        if size is not None:
            n = min(n, size)
        out = bytes(self._unread[:n])
        del self._unread[:n]
        return out

    def reset_input(self) -> None:
        self._unread.clear()

    def send_break(self, duration: float = 0.25) -> None:
        self._expect(BREAK, "a serial break")

    def close(self) -> None:
        self.closed = True

    def reopen(self) -> "RecordedTransport":
        """Open again after close() (a client's open after its close), the exchanges going on."""
        self.closed = False
        return self

    def assert_done(self) -> None:
        """Every expected exchange took place (and no write is left half made)."""
        left = self.exchanges[self.done:]
        assert not left and not self._pending, (
            f"recorded transport: {len(left)} exchanges did not take place, the next {left[:1]!r}"
            + (f"; {bytes(self._pending)!r} written in part" if self._pending else ""))
