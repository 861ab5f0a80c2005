"""The simulated autopilot's MAVLink endpoints: real UDP and TCP sockets, or an in-memory
pipe for the lockstep SITL, a .tlog of all traffic, and counting of everything malformed or
hostile.

Connection strings as pymavlink's: ``udpin:127.0.0.1:14550`` (a UDP server: every peer that
has sent a valid MAVLink packet in the last 10 s gets the telemetry; garbage never makes a
peer, and a dead peer never blocks the others), ``tcpin:127.0.0.1:5760`` (one client at a
time, via pymavlink), ``udpout:HOST:PORT`` (push to a listening GCS), ``pty:`` (a serial
port: a pseudo-terminal whose device path the companion opens as a UART). Loopback by
default.
A :class:`~companion.mavlink.transport.MemoryTransport` end given instead of a URL is served
the same way (each write of the companion is one datagram). Every packet sent advances that
endpoint's MAVLink sequence number.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
from collections import Counter
from pathlib import Path

from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.companion.mavlink.signing import SigningClock, enable_signing, load_key
from beesight.companion.mavlink.tlog import TlogWriter
from beesight.companion.mavlink.transport import MemoryTransport
from beesight.sitl.autopilot.ardupilot import SimAutopilot

log = logging.getLogger("beesight.sitl.mavlink")

PEER_TIMEOUT_S = 10.0


def _reset_buffer(parser) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


def _robust_parser(configure_parser):
    """A parser that turns malformed input into BAD_DATA, with the server's signing setup."""
    parser = mavlink.MAVLink(None, 0, 0)
    parser.robust_parsing = True
    configure_parser(parser)
    return parser


class BadSignature(mavlink.MAVLink_bad_data):
    """A datagram that MAVLink 2 signing refused (counted apart from malformed input)."""


def _signing_refusals(parser) -> int:
    """Packets the signing refused so far (see ``companion.signing.enable_signing``)."""
    return parser.signing.reject_count


def _parse_datagram(parser, data: bytes) -> list:
    """The messages of one whole datagram; unknown ids and garbage as one BAD_DATA, and a
    datagram the signing refused (pymavlink's ``reject_count`` moved) as
    one :class:`BadSignature`."""
    refused0 = _signing_refusals(parser)
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception as exc:  # pymavlink raises on some malformed frames
        msgs = [mavlink.MAVLink_bad_data(data, str(exc))]
    _reset_buffer(parser)  # a datagram is whole: never carry a fragment to the next
    if _signing_refusals(parser) > refused0:
        msgs = [m for m in msgs if _is_good(m)] + [BadSignature(data[:64], "bad signature")]
    return msgs


def _rejected(data: bytes, bad: list) -> mavlink.MAVLink_bad_data:
    """The one BAD_DATA a datagram with ``bad`` messages (or none at all) stands for."""
    return next((m for m in bad if isinstance(m, BadSignature)), None) or (
        mavlink.MAVLink_bad_data(data[:64], "not MAVLink")
    )


def _is_good(m) -> bool:
    # unknown message ids pass pymavlink's checks unverified (no CRC extra): not a peer
    return m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN")


class MemoryLink:
    """The autopilot's end of an in-memory pipe to the companion (lockstep SITL)."""

    def __init__(
        self, end: MemoryTransport, system_id: int, component_id: int, configure_parser
    ) -> None:
        self.end = end
        self.address = "memory"
        self.mav = mavlink.MAVLink(None, system_id, component_id)
        self._parser = _robust_parser(configure_parser)
        self._pending: list = []

    def recv_msg(self):
        while not self._pending:
            data = self.end.read_datagram()
            if not data:
                return None
            msgs = _parse_datagram(self._parser, data)
            self._pending.extend(m for m in msgs if _is_good(m))
            bad = [m for m in msgs if not _is_good(m)]
            if bad or not msgs:
                self._pending.append(_rejected(data, bad))
        return self._pending.pop(0)

    @property
    def idle(self) -> bool:
        """Nothing to read (checked before every physics step, so it is cheap)."""
        return not self._pending and not self.end.pending

    def write(self, packet: bytes) -> None:
        self.end.write(packet)

    def close(self) -> None:
        self.end.close()


class PtyLink:
    """A serial port for the simulated autopilot: the master side of a pseudo-terminal pair
    whose other side (``address``, e.g. /dev/pts/5) a companion opens as it would a flight
    controller's UART (``beesight fly --connect /dev/pts/5,921600``). Raw mode: no echo, no
    line discipline; bytes are a stream, parsed as one."""

    def __init__(self, system_id: int, component_id: int, configure_parser) -> None:
        import termios
        import tty

        self._master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        self.address = os.ttyname(slave)
        self._slave = slave  # kept open so the master never sees a hang-up between clients
        os.set_blocking(self._master, False)
        self.mav = mavlink.MAVLink(None, system_id, component_id)
        self._parser = _robust_parser(configure_parser)
        self._pending: list = []

    def recv_msg(self):
        if not self._pending:
            try:
                data = os.read(self._master, 65536)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:  # EIO: no client has the port open
                return None
            try:
                self._pending.extend(self._parser.parse_buffer(data) or [])
            except Exception as exc:  # pymavlink raises on some malformed frames
                self._pending.append(mavlink.MAVLink_bad_data(data[:64], str(exc)))
        return self._pending.pop(0) if self._pending else None

    def write(self, packet: bytes) -> None:
        view = memoryview(packet)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:  # the client does not read: drop, as a UART overruns
                return
            view = view[n:]

    def close(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)


class UdpServerLink:
    """A UDP server endpoint with one MAVLink parser per peer."""

    def __init__(
        self,
        host: str,
        port: int,
        system_id: int,
        component_id: int,
        configure_parser=lambda mav: None,
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address = f"udpin:{host}:{port}"
        self.mav = mavlink.MAVLink(None, system_id, component_id)
        self._parsers: dict[tuple, mavlink.MAVLink] = {}
        self.configure_parser = configure_parser
        self._alive: dict[tuple, float] = {}
        self._pending: list = []

    def recv_msg(self):
        if self._pending:
            return self._pending.pop(0)
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return None
            except ConnectionRefusedError:  # ICMP from a peer that went away
                continue
            parser = self._parsers.get(addr)
            if parser is None:
                parser = _robust_parser(self.configure_parser)
            msgs = _parse_datagram(parser, data)
            good = [m for m in msgs if _is_good(m)]
            if good:
                self._parsers[addr] = parser
                self._alive[addr] = time.monotonic()
                self._pending.extend(good)
            bad = [m for m in msgs if not _is_good(m)]
            if bad or not msgs:  # one BAD_DATA per datagram, whatever pymavlink split it into
                self._pending.append(_rejected(data, bad))
            if self._pending:
                return self._pending.pop(0)

    def write(self, packet: bytes) -> None:
        now = time.monotonic()
        for addr, seen in list(self._alive.items()):
            if now - seen > PEER_TIMEOUT_S and len(self._alive) > 1:
                del self._alive[addr]
                self._parsers.pop(addr, None)
                continue
            with contextlib.suppress(OSError):  # a dead peer must not block the live ones
                self.sock.sendto(packet, addr)

    def close(self) -> None:
        self.sock.close()


def open_link(
    url: str | MemoryTransport, system_id: int, component_id: int, configure_parser=lambda mav: None
):
    """``configure_parser(mav)`` is applied to every per-peer parser (signing)."""
    if isinstance(url, MemoryTransport):
        return MemoryLink(url, system_id, component_id, configure_parser)
    if url == "pty:":
        return PtyLink(system_id, component_id, configure_parser)
    if url.startswith("udpin:"):
        host, port = url[len("udpin:") :].rsplit(":", 1)
        return UdpServerLink(host, int(port), system_id, component_id, configure_parser)
    conn = mavutil.mavlink_connection(
        url, source_system=system_id, source_component=component_id, input=url.startswith("tcpin")
    )
    conn.mav.robust_parsing = True
    return conn


class MavlinkServer:
    def __init__(
        self,
        autopilot: SimAutopilot,
        urls: list[str | MemoryTransport],
        tlog_path: Path | None = None,
        signing_key_file: str = "",
        require_signing: bool = False,
    ) -> None:
        self.autopilot = autopilot
        self.counters: Counter[str] = Counter()
        self.links = []
        self._signing = None
        if signing_key_file:
            key = load_key(signing_key_file)
            clock = SigningClock(signing_key_file)
            self._signing = (key, clock, clock.initial(), require_signing)
        for url in urls:
            link = open_link(url, autopilot.system_id, autopilot.component_id, self._sign)
            self._sign(link.mav)
            self.links.append(link)
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        self.on_message = None  # sees each good message before the autopilot (the journal)

    def _sign(self, mav) -> None:
        """Sign what goes out and check what comes in (when a key is configured)."""
        if self._signing is not None:
            key, _clock, ts, require = self._signing
            enable_signing(mav, key, ts, link_id=0, require_signed=require)

    def poll(self) -> int:
        """Read everything waiting on every socket into the autopilot; returns messages."""
        n = 0
        ap = self.autopilot
        for conn in self.links:
            if getattr(conn, "idle", False):
                continue
            for _ in range(1000):  # bounded: a flood cannot starve the simulation
                try:
                    msg = conn.recv_msg()
                except Exception as exc:  # pymavlink raises on some malformed frames
                    self.counters["decode_error"] += 1
                    ap.counters["bad_data"] += 1
                    log.debug("malformed input on %s: %s", conn.address, exc)
                    continue
                if msg is None:
                    break
                if msg.get_type() == "BAD_DATA":
                    bad_sig = isinstance(msg, BadSignature)
                    self.counters["bad_signature" if bad_sig else "bad_data"] += 1
                    ap.counters["bad_data"] += 1
                    continue
                n += 1
                if self.tlog is not None:
                    self.tlog.write(ap.now_s, msg.get_msgbuf())
                if self.on_message is not None:
                    self.on_message(msg)
                try:
                    ap.handle(msg)
                except Exception:  # a message we mishandle must never stop the vehicle
                    self.counters["handler_error"] += 1
                    log.exception("error handling %s", msg.get_type())
        return n

    def flush(self) -> None:
        """Send the autopilot's outbox to every connected client."""
        ap = self.autopilot
        out, ap.outbox = ap.outbox, []
        for msg in out:
            packet = b""
            for conn in self.links:
                packet = msg.pack(conn.mav)
                conn.mav.seq = (conn.mav.seq + 1) % 256  # as MAVLink.send does
                try:
                    conn.write(packet)
                except OSError as exc:
                    self.counters["send_error"] += 1
                    log.debug("send failed on %s: %s", conn.address, exc)
            if self.tlog is not None and packet:
                self.tlog.write(ap.now_s, packet)
            self.counters["sent"] += 1

    def close(self) -> None:
        if self._signing is not None and self.links:
            self._signing[1].persist(max(link.mav.signing.timestamp for link in self.links))
        for conn in self.links:
            conn.close()
        if self.tlog is not None:
            self.tlog.close()
