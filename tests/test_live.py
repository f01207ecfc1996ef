"""The live view, read as a person's browser shows it: headless Chromium opens the page, and the
DevTools protocol reads what the page's Bokeh document holds (the data sources' lengths and values,
the status line) while rows are pushed. The expected values are the pushed rows themselves, in mm and
bar: a page that dropped, duplicated or mis-scaled rows fails.

Waits poll a condition with a generous deadline (only reached when the page is wrong); nothing here
asserts a time."""
from __future__ import annotations

import asyncio
import http.client
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from softcli.errors import InputError
from softcli.live import LiveView

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
DEADLINE_S = 120.0  # reached only when the page never shows what it should

needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary found: install Debian's "
                                    "`chromium` package (.ci/run does) to drive the live page")


def circle_row(i: int, condition: str, groups: int = 4, r_m: float = 0.02, offset_m: float = 0.0005) -> dict:
    """A log row of a tip on a circle, 0.5 mm beside its reference along y (so the error is 0.5 mm)."""
    a = 2 * math.pi * i / 40
    row = {"t": 0.025 * i, "condition": condition, "point": i // 10}
    for g in range(1, groups + 1):
        row[f"p{g}_cmd"] = 0.1 * g + 0.001 * i
        row[f"p{g}"] = 0.1 * g + 0.001 * i - 0.0005
    row.update(x=r_m * math.cos(a), y=r_m * math.sin(a), z=0.12, valid=1, frame=i + 1,
               x_ref=r_m * math.cos(a), y_ref=r_m * math.sin(a) + offset_m, z_ref=0.12)
    return row


# ----------------------------------------------------------------------------- a small DevTools client
class DevToolsError(Exception):
    """An error reply of the DevTools protocol, or an exception thrown in the page."""


class Chromium:
    """Headless Chromium on a page, and Runtime.evaluate over the DevTools websocket (tornado's client,
    which Bokeh's server already brings)."""

    def __init__(self, url: str, profile: Path):
        profile.mkdir(parents=True, exist_ok=True)
        args = [CHROMIUM, "--headless", "--disable-gpu", "--no-first-run", "--no-default-browser-check",
                "--disable-extensions", "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--disable-dev-shm-usage", "--window-size=1000,900", "--mute-audio",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0", f"--user-data-dir={profile}", url]
        if os.geteuid() == 0:
            args.insert(1, "--no-sandbox")  # Chromium refuses to run as root with its sandbox
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True)
        self.loop = asyncio.new_event_loop()
        self.ws = None
        self.next_id = 0
        try:
            port = self._devtools_port(profile / "DevToolsActivePort")
            page = until(lambda: self._page_target(port), "a page target in Chromium")
            from tornado.websocket import websocket_connect

            async def connect():  # inside the loop, so tornado binds the connection to it
                return await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=64 << 20)
            self.ws = self.loop.run_until_complete(connect())
        except BaseException:
            self.close()
            raise

    def _devtools_port(self, path: Path) -> int:
        def read():
            if self.proc.poll() is not None:
                raise AssertionError(f"chromium exited with code {self.proc.returncode}")
            lines = path.read_text().split() if path.is_file() else []
            return int(lines[0]) if len(lines) >= 2 else None
        return until(read, "Chromium's DevToolsActivePort file")

    @staticmethod
    def _page_target(port: int):
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            targets = json.load(r)
        return next((t for t in targets if t.get("type") == "page" and "webSocketDebuggerUrl" in t), None)

    def call(self, method: str, **params):
        async def go():
            self.next_id += 1
            me = self.next_id
            await self.ws.write_message(json.dumps({"id": me, "method": method, "params": params}))
            while True:
                msg = await self.ws.read_message()
                if msg is None:
                    raise AssertionError("the DevTools websocket closed")
                reply = json.loads(msg)
                if reply.get("id") == me:
                    return reply
        reply = self.loop.run_until_complete(asyncio.wait_for(go(), 60))
        if "error" in reply:  # e.g. "Execution context was destroyed" while a page loads: until() retries
            raise DevToolsError(f"{method}: {reply['error']}")
        return reply["result"]

    def open(self, url: str) -> dict:
        """Go to `url` and return the page's state once its Bokeh document has arrived."""
        self.call("Page.navigate", url=url)
        return until(lambda: self.evaluate(f"location.href === {json.dumps(url)}") and self.evaluate(PAGE_STATE),
                     f"the Bokeh document of {url}")

    def evaluate(self, expression: str):
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in res:
            raise DevToolsError(f"in the page: {res['exceptionDetails']}")
        return res["result"].get("value")

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
        self.loop.close()
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # its own session: the browser and its children
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)


def until(probe, what: str, deadline_s: float = DEADLINE_S):
    """probe() until it returns something other than None (or False); fail naming `what` at the deadline."""
    end = time.monotonic() + deadline_s
    last = None
    while time.monotonic() < end:
        try:
            last = probe()
        except (OSError, ValueError, DevToolsError) as e:  # a file, endpoint or page not there yet
            last = e
        if last is not None and last is not False and not isinstance(last, Exception):
            return last
        time.sleep(0.05)
    raise AssertionError(f"never saw {what} within {deadline_s:.0f} s (last: {last!r})")


# What the page's Bokeh document holds, read in the page. null until the document has arrived.
PAGE_STATE = """(() => {
  const doc = window.Bokeh && Bokeh.documents && Bokeh.documents[0];
  if (!doc) return null;
  const tip = doc.get_model_by_name('tip'), p = doc.get_model_by_name('pressure');
  const status = doc.get_model_by_name('status');
  if (!tip) return null;
  const col = (s, k) => Array.from(s.get_column(k) || []);
  return {n: tip.get_length() || 0,
          x_mm: col(tip, 'x_mm'), y_mm: col(tip, 'y_mm'), error_mm: col(tip, 'error_mm'),
          p_columns: p ? p.columns().sort() : [], p_n: p ? (p.get_length() || 0) : 0,
          p4_bar: p ? col(p, 'p4_bar') : [], p4_cmd_bar: p ? col(p, 'p4_cmd_bar') : [],
          status: status ? status.text : ''};
})()"""


def shows(state, n: int):
    """The page's state once it has taken in n rows or more, else None. Bokeh applies each model's
    change as it comes (the sources' streams, the status line), so all three are waited for."""
    if state and state["n"] >= n and state["p_n"] >= n and f"{state['n']} rows" in state["status"]:
        return state
    return None


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    """One headless Chromium for the module's page tests (each opens its own page)."""
    b = Chromium("about:blank", tmp_path_factory.mktemp("chromium-profile"))
    yield b
    b.close()


@pytest.fixture
def view(tmp_path):
    v = LiveView(tmp_path / "20261217-160000-tracking")
    yield v
    v.close()


@needs_chromium
def test_the_page_shows_each_pushed_row_as_it_arrives_in_mm_and_bar(view, browser):
    url = view.start()
    assert url.startswith("http://127.0.0.1:") and view.port > 0
    first = browser.open(url)
    assert first["n"] == 0 and "waiting for the first row" in first["status"]
    state = lambda: browser.evaluate(PAGE_STATE)  # noqa: E731

    rows = [circle_row(i, "circle") for i in range(30)]
    for r in rows:
        view.push(r)
    s = until(lambda: shows(state(), 30), "30 points on the page")
    assert s["n"] == 30 and s["p_n"] == 30  # each row once
    assert s["x_mm"] == pytest.approx([1e3 * r["x"] for r in rows], abs=1e-9)
    assert s["y_mm"] == pytest.approx([1e3 * r["y"] for r in rows], abs=1e-9)
    assert s["error_mm"] == pytest.approx([0.5] * 30, abs=1e-9)  # the 0.5 mm offset along y
    # any group count: four groups, measured and commanded, in bar as logged
    expected = ["t"] + [f"p{g}{c}_bar" for g in range(1, 5) for c in ("", "_cmd")]
    assert s["p_columns"] == sorted(expected)
    assert s["p4_bar"] == pytest.approx([r["p4"] for r in rows], abs=1e-12)
    assert s["p4_cmd_bar"] == pytest.approx([r["p4_cmd"] for r in rows], abs=1e-12)
    assert "circle" in s["status"] and "30 rows" in s["status"]

    more = [circle_row(i, "hold-2") for i in range(30, 50)]
    for r in more:
        view.push(r)
    s = until(lambda: shows(state(), 50), "the 20 further points")
    assert s["n"] == 50
    assert s["x_mm"][30:] == pytest.approx([1e3 * r["x"] for r in more], abs=1e-9)
    assert "hold-2" in s["status"] and "50 rows" in s["status"]
    last = more[-1]
    assert f"t = {last['t']:.2f} s" in s["status"] and "error 0.50 mm" in s["status"]
    view.close()
    with pytest.raises(OSError):  # the server is gone
        urllib.request.urlopen(url, timeout=5)


@pytest.mark.parametrize("groups", [2, 6])
def test_a_page_opened_mid_run_starts_with_the_rows_so_far_for_any_group_count(tmp_path, groups):
    """The document a new browser tab gets, built here without a browser from the same history."""
    from bokeh.document import Document
    v = LiveView(tmp_path / "run")
    rows = [circle_row(i, "circle", groups=groups) for i in range(25)]
    for r in rows:
        v.push(r)
    v._drain()  # what the server's thread does every DRAIN_MS
    doc = Document()
    v._make_document(doc)
    tip, p = doc.get_model_by_name("tip").data, doc.get_model_by_name("pressure").data
    assert list(tip["z_mm"]) == pytest.approx([120.0] * 25)
    assert list(tip["x_ref_mm"]) == pytest.approx([1e3 * r["x_ref"] for r in rows])
    assert sorted(p) == sorted(["t"] + [f"p{g}{c}_bar" for g in range(1, groups + 1) for c in ("", "_cmd")])
    assert list(p[f"p{groups}_bar"]) == pytest.approx([r[f"p{groups}"] for r in rows])
    status = doc.get_model_by_name("status").text
    shown = ", ".join(f"{rows[-1][f'p{g}']:.3f}" for g in range(1, groups + 1))
    assert "25 rows" in status and f"p = ({shown}) bar" in status
    v.close()


def runner_has_live() -> bool:
    import inspect

    from softcli.experiments.runner import run_experiment
    return "live" in inspect.signature(run_experiment).parameters


MID = 20  # the row at which the run waits for the page


@needs_chromium
@pytest.mark.skipif(not runner_has_live(), reason="softcli.experiments.runner.run_experiment has no live= yet")
def test_a_short_run_with_live_shows_its_log_rows_on_the_page_as_they_are_written(tmp_path, monkeypatch, browser):
    """The runner's own plumbing (run_experiment(live=True)) with a LiveView that, in the middle of
    the run and at its close, reads the page in Chromium. The simulated rig keeps simulated time, so
    the run waiting inside push() for the page changes nothing in the data."""
    import copy

    import pandas as pd

    import softcli.live
    from softcli.experiments.runner import run_experiment
    from softcli.experiments.spec import experiment_from_dict

    seen, errors = {}, []

    class Watched(LiveView):
        def start(self):
            url = super().start()
            self.pushed, self.page_open = 0, True
            seen["first"] = browser.open(url)
            return url

        def push(self, row):
            super().push(row)
            self.pushed += 1
            if self.pushed == MID:
                try:
                    seen["mid"] = self._page_at_least(MID)
                except BaseException as e:  # the runner would swallow it: kept for the test
                    errors.append(e)

        def close(self):
            try:
                if getattr(self, "page_open", False):
                    self.page_open = False
                    seen["end"] = self._page_at_least(self.pushed)
            except BaseException as e:
                errors.append(e)
            finally:
                super().close()

        def _page_at_least(self, n):
            return until(lambda: shows(browser.evaluate(PAGE_STATE), n), f"{n} rows on the page")

    monkeypatch.setattr(softcli.live, "LiveView", Watched)
    track = {"kind": "tracking", "name": "live-small", "dwell_s": 0.2, "average_samples": 3,
             "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 6},
                       {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": 4}]}
    res = run_experiment(experiment_from_dict(copy.deepcopy(track)), None, out=str(tmp_path / "out"),
                         progress=False, report=False, live=True)
    assert not errors, errors
    assert res["status"] == "complete"
    log = pd.read_csv(tmp_path / "out" / res["run_dir"].split("/")[-1] / "log.csv")
    assert len(log) > MID
    assert seen["first"]["n"] == 0
    mid, end = seen["mid"], seen["end"]
    assert mid["n"] == MID  # the page had exactly the rows written so far
    assert mid["x_mm"] == pytest.approx(1e3 * log["x"].to_numpy()[:MID], abs=1e-5)
    assert f"condition <b>{log['condition'][MID - 1]}</b>" in mid["status"]
    assert end["n"] == len(log)  # every log.csv row, once
    assert end["x_mm"] == pytest.approx(1e3 * log["x"].to_numpy(), abs=1e-5)
    assert end["y_mm"] == pytest.approx(1e3 * log["y"].to_numpy(), abs=1e-5)
    assert end["p4_bar"] == []  # the default robot has three groups
    assert end["p_columns"] == sorted(["t"] + [f"p{g}{c}_bar" for g in range(1, 4) for c in ("", "_cmd")])
    assert f"condition <b>{log['condition'].iloc[-1]}</b>" in end["status"] and f"{len(log)} rows" in end["status"]


def test_push_never_raises_and_close_is_idempotent(view):
    view.push({"t": 0.0, "x": 0.01})  # before start: queued, no server needed
    url = view.start()
    assert view.start() == url  # started once
    for junk in (None, 3, "row", {"t": "soon", "x": None, "p1": object()}, {}):
        view.push(junk)  # the control loop's call never raises
    conn = http.client.HTTPConnection("127.0.0.1", view.port, timeout=30)
    conn.request("GET", "/")
    page = conn.getresponse().read().decode()
    assert "<title>softcli live: 20261217-160000-tracking</title>" in page
    view.close()
    assert conn.sock.recv(1) == b""  # a connection still open when the view closes is closed with it
    conn.close()
    view.close()
    view.push(circle_row(0, "after"))  # after close: ignored
    LiveView("unused").close()  # closed before it started


def test_a_busy_port_is_one_clear_input_error(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        v = LiveView(tmp_path, port=port)
        with pytest.raises(InputError, match=rf"live view: cannot listen on 127\.0\.0\.1:{port} .*0 for any free one"):
            v.start()
        v.close()
