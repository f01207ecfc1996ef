"""The live view: a local Bokeh page that shows a run as its log rows arrive. No physics, no I/O but the page.

Why Bokeh's server: it is a maintained server with websocket push, binary array transport and plots,
so nothing here is hand-written JavaScript or a hand-rolled protocol.

The one rule that is not obvious: the control loop must never wait for the page. So `push` only
appends the row to a deque (atomic under the GIL, bounded, no lock, wrapped so it cannot raise), and
everything else happens on the server's own thread and event loop:
  - every DRAIN_MS a server callback moves the queued rows into a bounded columnar history, converting
    to the units at the edge (mm, bar) once;
  - every UPDATE_MS each open page streams the history rows it has not shown yet (one websocket
    message per page per tick, whatever the row rate: 40 Hz of rows become ~6 messages a second).
A page opened mid-run first receives the history kept so far (the last HISTORY_ROWS rows).

Pressure groups are read from the first row's keys (p1..pN, and p1_cmd..pN_cmd when present), so any
group count shows. Positions in the rows are SI [m] and are shown in mm; pressures are in bar already.

Interface (the runner's plumbing calls exactly this):
    view = LiveView(run_dir); url = view.start(); view.push(row) ...; view.close()
"""
from __future__ import annotations

import asyncio
import math
import re
import threading
from collections import deque
from pathlib import Path

from .errors import InputError

__all__ = ["LiveView", "HISTORY_ROWS", "DRAIN_MS", "UPDATE_MS"]

DRAIN_MS = 100  # queued rows -> history
UPDATE_MS = 150  # history -> each page (a batch per tick)
HISTORY_ROWS = 24_000  # kept for the page (10 min at 40 Hz); older rows roll off the page and the history
PENDING_ROWS = 100_000  # the queue's bound if the server thread were starved: the oldest rows are dropped
TIME_WINDOW_S = 60.0  # the time plots follow the last minute
PATH_WIDTH = 470  # px of each path view; the time plots span both
START_TIMEOUT_S = 60.0
PAGE_BUNDLES = ("bokeh", "bokeh-widgets")  # BokehJS bundles the page needs (Div is a widget)

_GROUP = re.compile(r"^p(\d+)$")
_TIP = ("t", "x_mm", "y_mm", "z_mm", "x_ref_mm", "y_ref_mm", "z_ref_mm", "error_mm")


def _num(v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f


def groups_of(row: dict) -> int:
    """The pressure-group count a row shows: the largest N of its p1..pN keys."""
    ns = [int(m.group(1)) for k in row if (m := _GROUP.match(str(k)))]
    return max(ns, default=0)


class _History:
    """Columns of the rows seen so far, in display units. Touched only on the server's thread."""

    def __init__(self):
        self.groups: int | None = None
        self.has_cmd = False
        self.cols: dict[str, list] = {}
        self.base = 0  # absolute index of the first row kept
        self.total = 0  # rows taken in so far
        self.last: dict | None = None  # the newest row, for the status line

    def _setup(self, row: dict) -> None:
        self.groups = groups_of(row)
        self.has_cmd = any(f"p{i}_cmd" in row for i in range(1, self.groups + 1))
        names = list(_TIP) + ["condition", "point"] + self.pressure_columns()
        self.cols = {n: [] for n in names}

    def pressure_columns(self) -> list[str]:
        g = self.groups or 0
        out = [f"p{i}_bar" for i in range(1, g + 1)]
        if self.has_cmd:
            out += [f"p{i}_cmd_bar" for i in range(1, g + 1)]
        return out

    def add(self, row: dict) -> None:
        if self.groups is None:
            self._setup(row)
        pos = [_num(row.get(k)) * 1e3 for k in ("x", "y", "z")]
        ref = [_num(row.get(k)) * 1e3 for k in ("x_ref", "y_ref", "z_ref")]
        point = _num(row.get("point"))
        v = dict(zip(("x_mm", "y_mm", "z_mm", "x_ref_mm", "y_ref_mm", "z_ref_mm"), pos + ref))
        v.update(t=_num(row.get("t")), condition=str(row.get("condition", "")),
                 point=int(point) if math.isfinite(point) else -1,
                 error_mm=math.dist(pos, ref) if all(map(math.isfinite, pos + ref)) else math.nan)
        for i in range(1, self.groups + 1):
            v[f"p{i}_bar"] = _num(row.get(f"p{i}"))
            if self.has_cmd:
                v[f"p{i}_cmd_bar"] = _num(row.get(f"p{i}_cmd"))
        for k, col in self.cols.items():  # every value made first: the columns keep one length
            col.append(v[k])
        self.total += 1
        self.last = v

    def trim(self) -> None:
        extra = len(self.cols.get("t", ())) - HISTORY_ROWS
        if extra > HISTORY_ROWS // 10:  # trim in chunks, not per row
            for v in self.cols.values():
                del v[:extra]
            self.base += extra

    def since(self, cursor: int, names) -> tuple[dict, int]:
        """The kept rows from absolute index `cursor` on, as columns; and the new cursor."""
        import numpy as np
        start = max(cursor, self.base) - self.base
        return {n: np.asarray(self.cols[n][start:], dtype=float) for n in names}, self.total


class LiveView:
    """A local page that shows a run as it goes: tip path against the reference (top and side views),
    the tip error, the pressures (measured solid, commanded dashed) and the current condition."""

    def __init__(self, run_dir, host: str = "127.0.0.1", port: int = 0):
        self.run_dir = Path(run_dir)
        self.host, self.port = host, int(port)
        self.url: str | None = None
        self.dropped = 0  # rows push() could not queue (never expected; counted rather than raised)
        self._pending: deque = deque(maxlen=PENDING_ROWS)
        self._history = _History()
        self._thread: threading.Thread | None = None
        self._loop = None  # the server thread's tornado IOLoop
        self._server = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._closed = False
        self._stopping = False
        self._lock = threading.Lock()  # start/close against each other, never taken by push

    # ------------------------------------------------------------------ the control loop's side
    def push(self, row: dict) -> None:
        """Queue one log row for the page. Never blocks, never raises."""
        try:
            if not self._closed:
                self._pending.append(dict(row))
        except Exception:  # a row that is not a mapping: counted, the run goes on
            self.dropped += 1

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> str:
        """Serve the page from a background thread; return its URL (port 0 = a free port)."""
        with self._lock:
            if self.url is not None:
                return self.url
            if self._closed:
                raise RuntimeError("live view: already closed")
            self._thread = threading.Thread(target=self._serve, name="softcli-live", daemon=True)
            self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            self.close()
            raise RuntimeError(f"live view: the server did not start within {START_TIMEOUT_S:.0f} s")
        if self._error is not None:
            err, self._error = self._error, None
            self.close()
            if isinstance(err, OSError):
                raise InputError(f"live view: cannot listen on {self.host}:{self.port} ({err.strerror or err}); "
                                 "give a free port, or 0 for any free one") from None
            raise err
        return self.url

    def close(self) -> None:
        """Stop the server and its thread. Idempotent; safe before start()."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            loop, thread = self._loop, self._thread
        if loop is not None:
            try:
                loop.add_callback(self._shutdown)
            except Exception:  # the loop already ended
                pass
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=10)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ the server's thread
    def _serve(self) -> None:
        loop = self._aloop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._server = self._make_server()
            from tornado.ioloop import IOLoop, PeriodicCallback
            self._loop = IOLoop.current()
            self._drain_cb = PeriodicCallback(self._drain, DRAIN_MS)
            self._drain_cb.start()
            self._server.start()
        except BaseException as e:  # reported by start() in the caller's thread
            self._error = e
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        if self._closed:  # close() came while the server was starting: it found no loop to stop
            loop.call_soon(self._shutdown)
        try:
            loop.run_forever()
        finally:
            try:
                loop.run_until_complete(loop.shutdown_asyncgens())
            except Exception:
                pass
            # tornado's close with all_fds closes every socket its streams registered: the pages'
            # websockets and keep-alive connections end with the server, not when the process does
            self._loop.close(all_fds=True)

    def _make_server(self):
        # Bokeh's BaseServer with sockets bound here, so that port 0 works and the websocket origin
        # check names the port actually bound (bokeh's Server would allow only localhost:<port>).
        from bokeh.application import Application
        from bokeh.application.handlers.function import FunctionHandler
        from bokeh.server.server import BaseServer
        from bokeh.server.tornado import BokehTornado
        from bokeh.server.util import bind_sockets
        from tornado.httpserver import HTTPServer
        from tornado.ioloop import IOLoop

        class Tornado(BokehTornado):
            def resources(self, absolute_url=None):
                # the page loads only the bundles its models use (plots and a Div): 1.6 MB of script
                # rather than 3.9 MB with WebGL, tables and MathJax, which a loaded lab PC parses slowly
                r = super().resources(absolute_url)
                return r.clone(components=[c for c in r.components if c in PAGE_BUNDLES])

        sockets, port = bind_sockets(self.host, self.port)
        try:
            origins = [f"{self.host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"]
            app = Tornado({"/": Application(FunctionHandler(self._make_document))},
                          extra_websocket_origins=origins, absolute_url=f"http://{self.host}:{port}",
                          log_function=lambda handler: None)  # no access log lines in the run's log
            http = HTTPServer(app)
            http.add_sockets(sockets)
        except BaseException:
            for s in sockets:
                s.close()
            raise
        self.port = port
        self.url = f"http://{self.host}:{port}/"
        return BaseServer(IOLoop.current(), app, http)

    def _shutdown(self) -> None:
        if self._stopping:  # close() and a start() that lost the race to it may both ask
            return
        self._stopping = True
        try:
            self._drain_cb.stop()
            self._server.stop(wait=False)
        finally:
            self._aloop.stop()

    def _drain(self) -> None:
        h = self._history
        while self._pending:
            row = self._pending.popleft()
            try:
                h.add(row)
            except Exception:  # a row that cannot be read: dropped, the page goes on
                self.dropped += 1
        h.trim()

    # ------------------------------------------------------------------ one page (one per browser tab)
    def _make_document(self, doc) -> None:
        _Page(doc, self._history, self.run_dir.name)


class _Page:
    """One browser session's figures and sources, fed from the shared history every UPDATE_MS."""

    def __init__(self, doc, history: _History, title: str):
        from bokeh.layouts import column, row
        from bokeh.models import ColumnDataSource, Div

        self.h = history
        self.cursor = 0
        self.pressure = None  # made when the first row tells the group count
        doc.title = f"softcli live: {title}"
        self.status = Div(text=self._status_text(), name="status", width=2 * PATH_WIDTH)
        self.tip = ColumnDataSource({n: [] for n in _TIP}, name="tip")
        self.now = ColumnDataSource({"x_mm": [], "y_mm": [], "z_mm": []}, name="now")
        top = self._path_figure("Tip path, top view", "x_mm", "y_mm", "x [mm]", "y [mm]")
        side = self._path_figure("Tip path, side view", "x_mm", "z_mm", "x [mm]", "z [mm]")
        self.err_fig = self._time_figure("Tip error", "error [mm]")
        self.err_fig.line("t", "error_mm", source=self.tip, line_width=2, color="#d62728")
        self.p_fig = self._time_figure("Pressures (measured solid, commanded dashed)", "pressure [bar]")
        self.p_fig.line(x=[], y=[], alpha=0)  # a renderer until the first row names the groups
        if history.groups is not None:
            self._make_pressure()
        doc.add_root(column(Div(text=f"<h2>softcli live: {title}</h2>"), self.status, row(top, side),
                            self.err_fig, self.p_fig))
        self.update()
        doc.add_periodic_callback(self.update, UPDATE_MS)

    def _path_figure(self, title, xk, yk, xlabel, ylabel):
        from bokeh.plotting import figure
        f = figure(title=title, x_axis_label=xlabel, y_axis_label=ylabel, match_aspect=True, height=380,
                   width=PATH_WIDTH, tools="pan,wheel_zoom,box_zoom,reset,save")
        f.line(xk, yk, source=self.tip, color="#1f77b4", line_width=2, alpha=0.8, legend_label="measured")
        f.line(xk.replace("_mm", "_ref_mm"), yk.replace("_mm", "_ref_mm"), source=self.tip, color="black",
               line_dash="dashed", line_width=1.5, legend_label="reference")  # drawn over the measured path
        f.scatter(xk, yk, source=self.now, size=10, color="#1f77b4", legend_label="now")
        f.legend.location = "top_left"
        f.legend.background_fill_alpha = 0.6
        return f

    def _time_figure(self, title, ylabel):
        from bokeh.models import DataRange1d
        from bokeh.plotting import figure
        f = figure(title=title, x_axis_label="t [s]", y_axis_label=ylabel, height=260, width=2 * PATH_WIDTH,
                   x_range=DataRange1d(follow="end", follow_interval=TIME_WINDOW_S, range_padding=0.02),
                   tools="pan,wheel_zoom,box_zoom,reset,save")
        return f

    def _make_pressure(self):
        from bokeh.models import ColumnDataSource
        from bokeh.palettes import Category10_10, turbo
        g = self.h.groups
        names = ["t"] + self.h.pressure_columns()
        self.pressure = ColumnDataSource({n: [] for n in names}, name="pressure")
        colours = Category10_10 if g <= 10 else turbo(g)
        for i in range(1, g + 1):
            col = colours[(i - 1) % len(colours)]
            self.p_fig.line("t", f"p{i}_bar", source=self.pressure, color=col, line_width=2, legend_label=f"p{i}")
            if self.h.has_cmd:
                self.p_fig.line("t", f"p{i}_cmd_bar", source=self.pressure, color=col, line_dash="dashed",
                                line_width=1.2, legend_label=f"p{i}")
        self.p_fig.legend.location = "top_left"
        self.p_fig.legend.orientation = "horizontal"
        self.p_fig.legend.click_policy = "hide"
        self.p_names = names

    def update(self) -> None:
        h = self.h
        if h.total <= self.cursor:
            return
        if self.pressure is None and h.groups is not None:
            self._make_pressure()
        tip, _ = h.since(self.cursor, _TIP)
        if self.pressure is not None:
            p, _ = h.since(self.cursor, self.p_names)
            self.pressure.stream(p, rollover=HISTORY_ROWS)
        self.cursor = h.total
        self.tip.stream(tip, rollover=HISTORY_ROWS)
        last = h.last
        self.now.data = {"x_mm": [last["x_mm"]], "y_mm": [last["y_mm"]], "z_mm": [last["z_mm"]]}
        self.status.text = self._status_text()

    def _status_text(self) -> str:
        last = self.h.last
        if last is None:
            return "<b>waiting for the first row</b>"
        err = last["error_mm"]
        bits = [f"condition <b>{_html(last['condition'])}</b>", f"point {last['point']}", f"t = {last['t']:.2f} s",
                f"error {err:.2f} mm" if math.isfinite(err) else "error: no reference",
                f"tip ({last['x_mm']:.1f}, {last['y_mm']:.1f}, {last['z_mm']:.1f}) mm"]
        g = self.h.groups or 0
        if g:
            bits.append("p = (" + ", ".join(f"{last[f'p{i}_bar']:.3f}" for i in range(1, g + 1)) + ") bar")
        bits.append(f"{self.h.total} rows")
        return " · ".join(bits)


def _html(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
