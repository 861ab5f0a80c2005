"""Autopilot kinds and flight modes, and each autopilot's numbers for its modes: the one
place the companion names a mode.

ArduCopter's ``custom_mode`` is its mode number (``enum class Mode::Number``,
ArduCopter/mode.h). PX4's is ``main << 16 | sub << 24`` (``px4_custom_mode.h``,
src/modules/commander); the AUTO sub-modes go by their own names here (``LOITER`` on PX4 is
AUTO.LOITER, its Hold)."""

from __future__ import annotations

import enum


class Mode(enum.StrEnum):
    """A flight mode by the autopilots' own name (equal to that string, so configuration
    values and logs compare directly)."""

    STABILIZE = "STABILIZE"
    ALT_HOLD = "ALT_HOLD"
    AUTO = "AUTO"
    GUIDED = "GUIDED"
    LOITER = "LOITER"
    RTL = "RTL"
    LAND = "LAND"
    POSHOLD = "POSHOLD"
    BRAKE = "BRAKE"
    MANUAL = "MANUAL"
    ALTCTL = "ALTCTL"
    POSCTL = "POSCTL"
    ACRO = "ACRO"
    OFFBOARD = "OFFBOARD"
    STABILIZED = "STABILIZED"
    TAKEOFF = "TAKEOFF"
    MISSION = "MISSION"


ARDUCOPTER_MODES = {
    Mode.STABILIZE: 0,
    Mode.ALT_HOLD: 2,
    Mode.AUTO: 3,
    Mode.GUIDED: 4,
    Mode.LOITER: 5,
    Mode.RTL: 6,
    Mode.LAND: 9,
    Mode.POSHOLD: 16,
    Mode.BRAKE: 17,
}
PX4_MAIN_MODES = {
    Mode.MANUAL: 1,
    Mode.ALTCTL: 2,
    Mode.POSCTL: 3,
    Mode.AUTO: 4,
    Mode.ACRO: 5,
    Mode.OFFBOARD: 6,
    Mode.STABILIZED: 7,
}
PX4_AUTO_SUB = {Mode.TAKEOFF: 2, Mode.LOITER: 3, Mode.MISSION: 4, Mode.RTL: 5, Mode.LAND: 6}
ENGAGED_MODES = frozenset({Mode.GUIDED, Mode.OFFBOARD})  # where the companion commands


class Autopilot(enum.Enum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    OTHER = "other"

    @property
    def engaged_mode(self) -> Mode:
        """The mode in which the companion commands: ArduPilot's GUIDED, PX4's OFFBOARD."""
        return Mode.OFFBOARD if self is Autopilot.PX4 else Mode.GUIDED


def mode_name(kind: Autopilot, custom_mode: int) -> str:
    """The :class:`Mode` a heartbeat's ``custom_mode`` is on ``kind``; an unknown one by its
    numbers (``MODE7``, ``PX4_4_9``)."""
    if kind is Autopilot.ARDUPILOT:
        for mode, number in ARDUCOPTER_MODES.items():
            if number == custom_mode:
                return mode
        return f"MODE{custom_mode}"
    if kind is Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for mode, number in PX4_MAIN_MODES.items():
            if number == main and mode is not Mode.AUTO:
                return mode
        if main == PX4_MAIN_MODES[Mode.AUTO]:
            for mode, number in PX4_AUTO_SUB.items():
                if number == sub:
                    return mode
        return f"PX4_{main}_{sub}"
    return f"MODE{custom_mode}"


def mode_numbers(kind: Autopilot, name: str) -> tuple[int, ...] | None:
    """MAV_CMD_DO_SET_MODE's custom mode (and PX4's sub mode) for ``name`` on ``kind``; None:
    that autopilot has no such mode."""
    if kind is Autopilot.PX4:
        if name in PX4_MAIN_MODES:
            return (PX4_MAIN_MODES[Mode(name)], 0)
        if name in PX4_AUTO_SUB:
            return (PX4_MAIN_MODES[Mode.AUTO], PX4_AUTO_SUB[Mode(name)])
        return None
    if name in ARDUCOPTER_MODES:
        return (ARDUCOPTER_MODES[Mode(name)],)
    return None
