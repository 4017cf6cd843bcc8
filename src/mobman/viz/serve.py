"""``mobman view RUN_DIR``: the run's report page, 3D view first, served on this machine.

:class:`ReportServer` writes the run's report (:func:`mobman.viz.report.write_report`) into
a temporary folder and serves it over HTTP on the loopback address only (127.0.0.1), with
Python's standard library: ``/`` is the page, ``/favicon.ico`` is empty, anything else is 404. When the run folder's
``result.npz`` changes (the run was written again), the next load of the page rebuilds it.
"""

from __future__ import annotations

import http.server
import tempfile
import threading
from pathlib import Path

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

    Raises
    ------
    FileNotFoundError
        ``folder`` has no run.
    ValueError
        ``port`` out of range.
    """

    def __init__(self, folder: str | Path, *, port: int = 0, urdf: str | Path | None = None,
                 animation: bool = True) -> None:
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"port: expected an integer in [0, 65535], got {port!r}")
        self.folder = Path(folder)
        self._urdf, self._animation = urdf, animation
        self._tmp = tempfile.TemporaryDirectory(prefix="mobman-view-")
        self._page = Path(self._tmp.name) / "report.html"
        self._stamp: float | None = None
        self._lock = threading.Lock()
        self._build()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (the standard library's name)
                if self.path == "/favicon.ico":     # browsers ask for it; none, and no error
                    self.send_response(204)
                    self.end_headers()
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

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), Handler)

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
        """The page's bytes, rebuilt first if the run was written again since."""
        with self._lock:
            if (self.folder / "result.npz").stat().st_mtime != self._stamp:
                self._build()
            return self._page.read_bytes()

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
        """Stop listening and remove the temporary page."""
        self.httpd.server_close()
        self._tmp.cleanup()

    def __enter__(self) -> "ReportServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
