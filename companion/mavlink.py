"""The one place pymavlink is imported, with MAVLink 2 switched on.

pymavlink picks its protocol version from the MAVLINK20 environment variable when mavutil is
first imported; setting it here, before that import, keeps the choice out of everyone else's
way. Import ``mavutil`` and ``mavlink`` from this module, never from pymavlink directly.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

__all__ = ["mavlink", "mavutil"]
