"""An MJPEG-over-HTTP camera server, as mjpg-streamer serves on companion boards.

``http://HOST:PORT/stream.mjpg`` is a multipart/x-mixed-replace stream of JPEG frames that
OpenCV's VideoCapture (and a browser) opens; ``/snapshot.jpg`` is the latest frame. Each part
carries ``X-Timestamp`` (the frame's simulation time, seconds). Loopback by default.
"""

from __future__ import annotations

import logging
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

log = logging.getLogger("beesight.sitl.mjpeg")
BOUNDARY = "beesightframe"


class MjpegServer:
    def __init__(self, host: str = "127.0.0.1", port: int = 8080, quality: int = 90) -> None:
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._t_s = 0.0
        self._seq = 0
        self._closed = False
        self.quality = quality
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, fmt, *args):  # quiet
                log.debug(fmt, *args)

            def do_GET(self):  # noqa: N802 - http.server's API
                if self.path.startswith("/stream.mjpg"):
                    return server._stream(self)
                if self.path.startswith("/snapshot.jpg"):
                    return server._snapshot(self)
                self.send_error(404, "try /stream.mjpg or /snapshot.jpg")

        self.httpd = ThreadingHTTPServer((host, port), Handler)
        self.httpd.daemon_threads = True
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def url(self) -> str:
        host = self.httpd.server_address[0]
        return f"http://{host}:{self.port}/stream.mjpg"

    def publish(self, bgr: np.ndarray, t_s: float) -> None:
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            return
        with self._cond:
            self._jpeg, self._t_s = buf.tobytes(), t_s
            self._seq += 1
            self._cond.notify_all()

    def _snapshot(self, h: BaseHTTPRequestHandler) -> None:
        with self._cond:
            jpeg, t = self._jpeg, self._t_s
        if jpeg is None:
            h.send_error(503, "no frame yet")
            return
        h.send_response(200)
        h.send_header("Content-Type", "image/jpeg")
        h.send_header("Content-Length", str(len(jpeg)))
        h.send_header("X-Timestamp", f"{t:.6f}")
        h.end_headers()
        h.wfile.write(jpeg)

    def _stream(self, h: BaseHTTPRequestHandler) -> None:
        h.send_response(200)
        h.send_header("Cache-Control", "no-cache")
        h.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        h.end_headers()
        seen = -1
        try:
            while True:
                with self._cond:
                    self._cond.wait_for(lambda s=seen: self._seq != s or self._closed, timeout=1.0)
                    if self._closed:
                        return
                    if self._seq == seen or self._jpeg is None:
                        continue
                    jpeg, t, seen = self._jpeg, self._t_s, self._seq
                h.wfile.write(
                    f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}"
                    f"\r\nX-Timestamp: {t:.6f}\r\n\r\n".encode()
                    + jpeg
                    + b"\r\n"
                )
                h.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            return

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self.httpd.shutdown()
        self.httpd.server_close()
