"""Serving the viewer page on localhost: a small HTTP server in a background thread.

:func:`serve_page` starts it and returns a :class:`ViewerServer` with the URL and a
``stop()``; the page is the same self-contained HTML that ``--html`` writes, so the browser
fetches nothing else.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from lowlevel.errors import InputError

__all__ = ["ViewerServer", "serve_page"]


@dataclass
class ViewerServer:
    """A running viewer server.

    Attributes:
        url: the page's address (``http://127.0.0.1:<port>/``).
        port: the TCP port it listens on.
    """

    url: str
    port: int
    _httpd: ThreadingHTTPServer
    _thread: threading.Thread

    def stop(self) -> None:
        """Shut the server down and wait for its thread."""
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5.0)

    def wait(self) -> None:
        """Block until the server stops (Ctrl-C raises KeyboardInterrupt here)."""
        while self._thread.is_alive():
            self._thread.join(timeout=0.5)


def serve_page(page: str, port: int = 0, host: str = "127.0.0.1") -> ViewerServer:
    """Serve the HTML ``page`` at ``/`` (and ``/index.html``) on ``host:port``.

    Args:
        page: the page's text.
        port: TCP port; 0 picks a free one.
        host: the address to listen on (default loopback only).

    Raises:
        InputError: the port cannot be opened.
    """
    body = page.encode("utf-8")

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 (http.server's name)
            if self.path.split("?", 1)[0] not in ("/", "/index.html"):
                self.send_error(404, "only the viewer page is served here")
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args) -> None:  # noqa: A002
            return  # quiet: the command prints the URL once

    try:
        httpd = ThreadingHTTPServer((host, int(port)), Handler)
    except OSError as exc:
        raise InputError(f"--port {port}: cannot listen on {host}:{port}: {exc.strerror}") from None
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, name="tamp-view", daemon=True)
    thread.start()
    actual = int(httpd.server_address[1])
    return ViewerServer(f"http://{host}:{actual}/", actual, httpd, thread)
