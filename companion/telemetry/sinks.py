"""Where the telemetry goes: ``flight.mcap`` in the run folder and, with ``fly --live``, a
Foxglove WebSocket server; the companion's log lines go to both."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import foxglove

from beesight.companion.telemetry.layout import (
    CLOCK_METADATA,
    LAYOUT_FILE,
    MCAP_FILE,
    layout_json,
)
from beesight.companion.telemetry.messages import Telemetry
from beesight.config.errors import ConfigError
from beesight.vision.config import RegionsConfig


class _LogHandler(logging.Handler):
    def __init__(self, sink: Telemetry, clock) -> None:
        super().__init__(logging.INFO)
        self.sink, self.clock = sink, clock

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.sink.log_line(record, self.clock.now())
        except Exception:  # a log line must never take the loop down
            self.handleError(record)


class TelemetrySinks:
    """The run's telemetry: ``flight.mcap`` in the run folder (every frame, full size) and,
    with ``live``, a Foxglove WebSocket server (images throttled and downscaled).

    ``listeners``: the frame listeners to give each avoidance loop; ``close()`` at the end."""

    def __init__(
        self,
        regions: RegionsConfig,
        clock,
        mcap_path: Path | None = None,
        live: tuple[str, int] | None = None,
        live_image_every: int = 3,
        live_image_scale: float = 0.5,
    ) -> None:
        offset = time.time() - (clock.now() if clock is not None else 0.0)
        self.sinks: list[Telemetry] = []
        self.file: Telemetry | None = None  # the MCAP's (the SITL adds its truth to it)
        self.writer = self.server = None
        self._handlers: list[logging.Handler] = []
        if mcap_path is not None:
            ctx = foxglove.Context()
            self.writer = foxglove.open_mcap(mcap_path, allow_overwrite=True, context=ctx)
            # the loop's clock + this = the Unix time of the log times (ties other logs to it)
            self.writer.write_metadata(CLOCK_METADATA, {"unix_minus_clock_s": repr(offset)})
            self.file = Telemetry(ctx, regions, offset)
            self.sinks.append(self.file)
            (mcap_path.parent / LAYOUT_FILE).write_text(layout_json())
        if live is not None:
            ctx = foxglove.Context()
            host, port = live
            try:
                self.server = foxglove.start_server(
                    name="beesight", host=host, port=port, context=ctx
                )
            except RuntimeError as exc:  # FoxgloveError: the port taken, the host not ours
                self.close()
                raise ConfigError(f"--live {host}:{port}: cannot serve ({exc})") from exc
            self.sinks.append(
                Telemetry(ctx, regions, offset, live_image_every, live_image_scale, 32, 60)
            )
        root = logging.getLogger("beesight")
        for sink in self.sinks:
            handler = _LogHandler(sink, clock)
            root.addHandler(handler)
            self._handlers.append(handler)

    @classmethod
    def for_run(cls, cfg, clock, log_dir: Path | None, live) -> TelemetrySinks:
        """``flight.mcap`` in ``log_dir`` unless ``[companion] mcap_log`` is off; ``live``."""
        on = log_dir is not None and cfg.companion.mcap_log
        return cls(cfg.vision.regions, clock, log_dir / MCAP_FILE if on else None, live)

    @classmethod
    def none(cls) -> TelemetrySinks:
        """No sink (before the link's clock is known, or with logging off)."""
        return cls(RegionsConfig(), None)

    @property
    def listeners(self) -> tuple:
        return tuple(s.on_frame for s in self.sinks)

    @property
    def live_port(self) -> int | None:
        return None if self.server is None else self.server.port

    def close(self) -> None:
        root = logging.getLogger("beesight")
        for handler in self._handlers:
            root.removeHandler(handler)
        self._handlers = []
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None


def parse_live(addr: str | None) -> tuple[str, int]:
    """``[HOST:]PORT`` or ``HOST`` for ``fly --live``; loopback and Foxglove's 8765 by default."""
    host, port = "127.0.0.1", 8765
    if addr:
        if ":" in addr:
            h, p = addr.rsplit(":", 1)
            host, port = h or host, int(p)
        elif addr.isdigit():
            port = int(addr)
        else:
            host = addr
    return host, port
