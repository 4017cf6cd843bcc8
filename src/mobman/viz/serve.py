"""``mobman view RUN_DIR``: the run's report page, 3D view first, served on this machine.

:class:`ReportServer` writes the run's report (:func:`mobman.viz.report.write_report`) into
a temporary folder and serves it over HTTP on the loopback address only (127.0.0.1), with
Python's standard library: ``/`` is the page, ``/favicon.ico`` is empty, anything else is 404. When the run folder's
``result.npz`` changes (the run was written again), the next load of the page rebuilds it.

With a :class:`~mobman.viz.live.LiveFeed` (``mobman run --view``) the same server follows a run
as it computes: until the feed's run ends ``/`` is the live page of the run's start and
``/events`` streams the samples as Server-Sent Events (``event: samples``, ``data:`` the JSON of
:meth:`LiveFeed.frames <mobman.viz.live.LiveFeed.frames>`, ``id:`` the last frame's index, so
that a reconnecting page resumes; then ``event: done``); after it, ``/`` is the run's report.
"""

from __future__ import annotations

import http.server
import json
import tempfile
import threading
from pathlib import Path
from typing import Any

__all__ = ["ReportServer"]


class ReportServer:
    """The report of one run folder, served on ``http://127.0.0.1:PORT/``.

    Parameters
    ----------
    folder : str or Path
        A run folder written by ``mobman run``.
    port : int
        TCP port on 127.0.0.1 (0: a free one, see :attr:`url`).
    urdf : str or Path, optional
        The robot's URDF, if it is not where its import found it.
    animation : bool
        False: the light page, without the 3D view.
    live : LiveFeed, optional
        Serve this run's live page and samples until it ends (the folder may hold an older
        run, or nothing, until then).

    Raises
    ------
    FileNotFoundError
        ``folder`` has no run.
    ValueError
        ``port`` out of range.
    """

    def __init__(self, folder: str | Path, *, port: int = 0, urdf: str | Path | None = None,
                 animation: bool = True, live: Any = None) -> None:
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"port: expected an integer in [0, 65535], got {port!r}")
        self.folder = Path(folder)
        self._urdf, self._animation, self.live = urdf, animation, live
        self._stamp: float | None = None
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="mobman-view-")
        self._page = Path(self._tmp.name) / "report.html"
        npz = self.folder / "result.npz"
        self._before = npz.stat().st_mtime if live is not None and npz.is_file() else None
        if live is None:
            self._build()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (the standard library's name)
                if self.path == "/favicon.ico":     # browsers ask for it; none, and no error
                    self.send_response(204)
                    self.end_headers()
                    return
                if self.path.split("?", 1)[0] == "/events" and server.live is not None:
                    server._events(self)
                    return
                if self.path.split("?", 1)[0] not in ("/", "/index.html", "/report.html"):
                    self.send_error(404, "only / is served")
                    return
                try:
                    body = server.page()
                except (OSError, ValueError) as exc:
                    self.send_error(500, str(exc).splitlines()[0][:200])
                    return
                self.send_response(200)
                self.send_header("Content-Type", "text/html; charset=utf-8")
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:   # quiet
                pass

        try:
            self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), Handler)
        except OSError:
            self._tmp.cleanup()
            raise

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/"

    def _build(self) -> None:
        from mobman.viz.report import write_report

        stamp = (self.folder / "result.npz").stat().st_mtime
        write_report(self.folder, output=self._page, animation=self._animation, urdf=self._urdf)
        self._stamp = stamp

    def page(self) -> bytes:
        """The page's bytes, rebuilt first if the run was written again since.

        With a live feed: its page until its run ends (a page that reloads itself before the
        run began), then the report.
        """
        live = self.live
        if live is not None and not live.done:
            return live.page() or _WAITING
        npz = self.folder / "result.npz"
        if live is not None and (not npz.is_file() or npz.stat().st_mtime == self._before):
            return _message_page(f"mobman run: {live.error or 'the run wrote no result'}")
        with self._lock:
            if (self.folder / "result.npz").stat().st_mtime != self._stamp:
                self._build()
            return self._page.read_bytes()

    def _events(self, handler: http.server.BaseHTTPRequestHandler) -> None:
        """Stream the live feed's frames to one page (Server-Sent Events) until the run ends."""
        live = self.live
        since = 0
        query = handler.path.partition("?")[2]
        last = handler.headers.get("Last-Event-ID") or dict(p.partition("=")[::2] for p in query.split("&")
                                                             if p).get("since")
        try:
            since = max(0, int(last) + (1 if handler.headers.get("Last-Event-ID") else 0)) if last else 0
        except ValueError:
            since = 0
        handler.send_response(200)
        handler.send_header("Content-Type", "text/event-stream; charset=utf-8")
        handler.send_header("Cache-Control", "no-store")
        handler.end_headers()
        out = handler.wfile
        try:
            out.write(b"retry: 1000\n\n")
            out.flush()
            idle = 0.0
            while not self._stopping.is_set():
                frames, nxt = live.frames(since)
                if frames is not None:
                    out.write(f"id: {nxt - 1}\nevent: samples\ndata: {json.dumps(frames)}\n\n".encode())
                    out.flush()
                    since, idle = nxt, 0.0
                    continue
                if live.done:
                    out.write(f"event: done\ndata: {json.dumps({'error': live.error})}\n\n".encode())
                    out.flush()
                    return
                if not live.wait(since, 0.5):
                    idle += 0.5
                    if idle >= 10:       # a comment: proxies and browsers keep the stream open
                        out.write(b": waiting\n\n")
                        out.flush()
                        idle = 0.0
        except (BrokenPipeError, ConnectionResetError):   # the page was closed
            return

    def start(self) -> threading.Thread:
        """Serve on a background thread, until :meth:`close`.

        Returns
        -------
        threading.Thread
            The serving thread (a daemon; started once).
        """
        if self._thread is None:
            self._thread = threading.Thread(target=self.serve, name="mobman-view", daemon=True)
            self._thread.start()
        return self._thread

    def serve(self, duration: float | None = None) -> None:
        """Serve until interrupted (Ctrl-C), or for ``duration`` seconds."""
        timer = None
        if duration is not None:
            timer = threading.Timer(float(duration), self.httpd.shutdown)
            timer.daemon = True
            timer.start()
        try:
            self.httpd.serve_forever(poll_interval=0.2)
        finally:
            if timer is not None:
                timer.cancel()

    def close(self) -> None:
        """Stop serving (the streams end within a second), stop listening and remove the page."""
        self._stopping.set()
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join(10)
            self._thread = None
        self.httpd.server_close()
        self._tmp.cleanup()

    def __enter__(self) -> "ReportServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_WAITING = (b"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><meta http-equiv=\"refresh\" content=\"1\">"
            b"<title>mobman run</title></head><body><p>The run is being prepared...</p></body></html>\n")


def _message_page(text: str) -> bytes:
    import html

    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>mobman</title></head><body><p>"
            f"{html.escape(text)}</p></body></html>\n").encode("utf-8")
