"""Headless Chromium driven over the DevTools protocol, for the 3D view's checks and screenshots.

:class:`HeadlessPage` starts Debian's ``chromium`` headless with software GL (SwiftShader;
no GPU needed), talks to it over ``--remote-debugging-pipe`` (the protocol's JSON messages
on two pipes; no port, no websocket, Python's standard library only), opens one page and
records its console errors, uncaught exceptions and every request it made. The tests use it
to check the report's 3D view; ``scripts/screenshot_viewer.py`` and the docs' screenshots
use it too.
"""

from __future__ import annotations

import base64
import json
import os
import queue
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["find_chromium", "HeadlessPage", "BrowserError", "CHROMIUM_FLAGS"]

#: Flags of the headless browser: software WebGL, nothing fetched in the background.
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--ignore-gpu-blocklist", "--no-first-run", "--no-default-browser-check",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-extensions", "--disable-quic", "--hide-scrollbars", "--mute-audio")


class BrowserError(RuntimeError):
    """The browser did not start, answered with an error, or did not answer in time."""


def find_chromium() -> str | None:
    """The chromium executable on PATH (``chromium``, ``chromium-browser``), or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


class HeadlessPage:
    """One page in a headless Chromium, as a context manager.

    Parameters
    ----------
    width, height : int
        The window's size in CSS pixels.
    timeout : float
        Seconds to wait for any one answer of the browser.
    executable : str, optional
        The browser (default: :func:`find_chromium`).

    Attributes
    ----------
    errors : list of str
        Console messages of level error, uncaught exceptions and log entries of level error.
    requests : list of str
        The URL of every request the page made.
    """

    def __init__(self, *, width: int = 1280, height: int = 900, timeout: float = 30.0,
                 executable: str | None = None) -> None:
        exe = executable or find_chromium()
        if exe is None:
            raise BrowserError("chromium not found (Debian: apt-get install -y chromium)")
        if not (isinstance(width, int) and isinstance(height, int) and 100 <= width <= 8000 and 100 <= height <= 8000):
            raise ValueError(f"width, height: expected integers in [100, 8000], got {width!r}, {height!r}")
        self.timeout = float(timeout)
        self.errors: list[str] = []
        self.requests: list[str] = []
        self._profile = tempfile.mkdtemp(prefix="mobman-chromium-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def fds() -> None:   # in the child: the protocol's pipes become fds 3 (in) and 4 (out)
            import fcntl

            a, b = fcntl.fcntl(to_child_r, fcntl.F_DUPFD, 10), fcntl.fcntl(from_child_w, fcntl.F_DUPFD, 10)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self._proc = subprocess.Popen(
            [exe, *CHROMIUM_FLAGS, "--remote-debugging-pipe", f"--user-data-dir={self._profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=fds, close_fds=False)
        os.close(to_child_r)
        os.close(from_child_w)
        self._next = 0
        self._answers: dict[int, dict] = {}
        self._events: "queue.Queue[dict]" = queue.Queue()
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._session: str | None = None
        try:
            target = self._call("Target.createTarget", {"url": "about:blank", "newWindow": False})["targetId"]
            self._session = self._call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                self.call(f"{domain}.enable")
            self.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                             "deviceScaleFactor": 1, "mobile": False})
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ protocol
    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._from_child, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                with self._cond:
                    self._answers[-1] = {"error": {"message": "the browser closed the pipe"}}
                    self._cond.notify_all()
                return
            buf += chunk
            while b"\0" in buf:
                raw, buf = buf.split(b"\0", 1)
                msg = json.loads(raw)
                if "id" in msg:
                    with self._cond:
                        self._answers[msg["id"]] = msg
                        self._cond.notify_all()
                else:
                    self._event(msg)

    def _event(self, msg: dict) -> None:
        method, p = msg.get("method"), msg.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            self.errors.append("console: " + " ".join(str(a.get("value", a.get("description", "")))
                                                      for a in p.get("args", [])))
        elif method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            self.errors.append("exception: " + str(d.get("exception", {}).get("description", d.get("text", ""))))
        elif method == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            self.errors.append("log: " + str(p["entry"].get("text", "")))
        elif method == "Network.requestWillBeSent":
            self.requests.append(str(p.get("request", {}).get("url", "")))
        self._events.put(msg)

    def _call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._next += 1
        mid = self._next
        msg: dict[str, Any] = {"id": mid, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        with self._cond:
            while mid not in self._answers:
                if -1 in self._answers:
                    raise BrowserError(f"{method}: {self._answers[-1]['error']['message']}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise BrowserError(f"{method}: no answer in {self.timeout:g} s")
                self._cond.wait(left)
            answer = self._answers.pop(mid)
        if "error" in answer:
            raise BrowserError(f"{method}: {answer['error'].get('message', answer['error'])}")
        return answer.get("result", {})

    def call(self, method: str, params: dict | None = None) -> dict:
        """Send one protocol command to the page and return its result."""
        return self._call(method, params, self._session)

    # ------------------------------------------------------------------ page
    def goto(self, url: str | Path, *, wait: float | None = None) -> None:
        """Open ``url`` (a path opens as ``file://``) and wait for its load event."""
        if isinstance(url, Path) or not str(url).split(":", 1)[0] in ("file", "http", "data", "about"):
            url = Path(url).resolve().as_uri()
        while not self._events.empty():
            self._events.get_nowait()
        self.call("Page.navigate", {"url": str(url)})
        deadline = time.monotonic() + (wait or self.timeout)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError(f"{url}: not loaded in {wait or self.timeout:g} s")
            try:
                msg = self._events.get(timeout=left)
            except queue.Empty:
                continue
            if msg.get("method") == "Page.loadEventFired":
                return

    def evaluate(self, expression: str, *, await_promise: bool = True) -> Any:
        """The value of a JavaScript expression (awaited if it is a Promise), as JSON."""
        r = self.call("Runtime.evaluate", {"expression": expression, "awaitPromise": await_promise,
                                           "returnByValue": True})
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise BrowserError(f"{expression[:80]}: {d.get('exception', {}).get('description', d.get('text'))}")
        return r.get("result", {}).get("value")

    def screenshot(self, clip: dict | None = None, *, full_page: bool = False) -> bytes:
        """A PNG of the page: the viewport, ``clip`` ({x, y, width, height} in page pixels),
        or the whole page."""
        params: dict[str, Any] = {"format": "png", "captureBeyondViewport": bool(full_page or clip)}
        if full_page and clip is None:
            m = self.call("Page.getLayoutMetrics")["cssContentSize"]
            clip = {"x": 0, "y": 0, "width": m["width"], "height": m["height"]}
        if clip is not None:
            params["clip"] = {**clip, "scale": 1}
        return base64.b64decode(self.call("Page.captureScreenshot", params)["data"])

    def element_box(self, selector: str) -> dict:
        """The page-pixel box {x, y, width, height} of the first element matching ``selector``."""
        box = self.evaluate(f"(() => {{ const r = document.querySelector({json.dumps(selector)})"
                            ".getBoundingClientRect(); return {x: r.left + scrollX, y: r.top + scrollY, "
                            "width: r.width, height: r.height}; })()")
        if not box:
            raise BrowserError(f"{selector}: no such element")
        return box

    def close(self) -> None:
        """End the browser (only the process this page started) and remove its profile."""
        try:
            if self._session is not None:
                self._call("Browser.close")
        except BrowserError:
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=10)
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> "HeadlessPage":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
