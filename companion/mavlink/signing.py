"""MAVLink 2 message signing: the key from a file, never from the command line, and a
signing timestamp persisted beside it so that a restart never reuses one.

Key file: either 64 hex digits (the 32-byte key) or a passphrase, whose SHA-256 is the key:
the same derivation as MAVProxy's ``signing setup PASSPHRASE``, which also installs the key on
an ArduPilot autopilot.
"""

from __future__ import annotations

import hashlib
import math
import re
import time
from pathlib import Path

from beesight.config.errors import ConfigError

SIGNING_EPOCH_S = 1_420_070_400  # 2015-01-01T00:00:00Z; MAVLink timestamps count 10 us from it


def load_key(path: str | Path) -> bytes:
    path = Path(path)
    try:
        text = path.read_text().strip()
    except OSError as exc:
        raise ConfigError(f"cannot read signing key: {exc.strerror}", source=str(path)) from None
    if not text:
        raise ConfigError("signing key file is empty", source=str(path))
    if re.fullmatch(r"[0-9a-fA-F]{64}", text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode()).digest()


PERSIST_EVERY_S = 10.0
PERSIST_AHEAD_S = 30.0  # saved this far ahead: a power cut cannot lead to reuse


class SigningClock:
    """Signing timestamps (10 us units since 2015) that only ever increase, across restarts:
    kept in ``KEYFILE.timestamp``, saved every 10 s while running (and on a clean close) a
    30 s margin ahead of the one in use, and restored as the maximum of the saved one and
    the current time (the MAVLink signing rule: a timestamp is never used twice). A board
    without a real-time clock that loses power therefore starts past every timestamp it
    used, even though its own clock restarts in 1970."""

    def __init__(self, key_path: str | Path) -> None:
        self.path = Path(f"{key_path}.timestamp")

    def initial(self) -> int:
        now = int((time.time() - SIGNING_EPOCH_S) * 1e5)
        try:
            last = int(self.path.read_text().strip())
        except (OSError, ValueError):
            last = 0
        return max(now, last + 1)

    def persist(self, timestamp: int, ahead_s: float = 0.0) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(str(int(timestamp + ahead_s * 1e5)))
        tmp.replace(self.path)


def enable_signing(
    mav, key: bytes, timestamp: int, link_id: int = 0, require_signed: bool = True
) -> None:
    """Sign everything ``mav`` (a pymavlink MAVLink object) sends; reject unsigned input
    unless ``require_signed`` is False. Wrong-key and replayed packets are always rejected.
    Every refused packet counts once in ``mav.signing.reject_count``: pymavlink counts an
    unsigned packet it refuses only when an ``allow_unsigned_callback`` said no
    (``MAVLink.decode``), so a refusing one is set rather than None."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    mav.signing.allow_unsigned_callback = _refuse_unsigned if require_signed else _accept_unsigned


def _refuse_unsigned(_mav, _msg_id: int) -> bool:
    return False


def _accept_unsigned(_mav, _msg_id: int) -> bool:
    return True


class LinkSigning:
    """A link's MAVLink 2 signing: the key from ``key_file`` on ``mav``, the timestamp started
    from (and persisted to) the file beside it."""

    def __init__(self, mav, key_file: str | Path, link_id: int, require_signed: bool) -> None:
        self.mav = mav
        self.clock = SigningClock(key_file)
        enable_signing(
            mav,
            load_key(key_file),
            self.clock.initial(),
            link_id=link_id,
            require_signed=require_signed,
        )
        self._last_persist_s = -math.inf

    def upkeep(self, now_s: float) -> None:
        """Save the timestamp (ahead of use) every PERSIST_EVERY_S."""
        if now_s - self._last_persist_s >= PERSIST_EVERY_S:
            self._last_persist_s = now_s
            self.clock.persist(self.mav.signing.timestamp, PERSIST_AHEAD_S)

    def close(self) -> None:
        self.clock.persist(self.mav.signing.timestamp)
