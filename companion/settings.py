"""Configuration of the companion process (``[companion]`` in config/default.toml)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from beesight.config.schema import Section, setting


@dataclass(frozen=True)
class LinkConfig(Section):
    """The MAVLink link: who we are, whom we obey, what we ask for."""

    source_system: int = setting(1, ge=1, le=255, help="our system id (the vehicle's)")
    source_component: int = setting(191, ge=1, le=255, help="MAV_COMP_ID_ONBOARD_COMPUTER")
    target_system: int = setting(1, ge=1, le=255, help="the autopilot's system id")
    target_component: int = setting(1, ge=1, le=255, help="the autopilot's component id")
    heartbeat_timeout_s: float = setting(
        3.0, gt=0.5, le=30.0, help="autopilot silent this long = link lost"
    )
    connect_timeout_s: float = setting(30.0, gt=0.0, le=600.0)
    attitude_rate_hz: float = setting(50.0, gt=0.0, le=400.0)
    position_rate_hz: float = setting(20.0, gt=0.0, le=400.0)
    heartbeat_rate_hz: float = setting(
        10.0, ge=1.0, le=50.0, help="asked of the autopilot: a mode change is known this soon"
    )
    signing_key_file: str = setting("", help="MAVLink 2 signing key (file); '' = no signing")
    accept_unsigned: bool = setting(
        False, help="with a key: also accept unsigned input (refused by default)"
    )


@dataclass(frozen=True)
class FailsafeConfig(Section):
    stale_frame_ms: float = setting(
        300.0, ge=20.0, le=5000.0, help="newest frame older than this: hold (zero velocity)"
    )
    camera_lost_s: float = setting(
        2.0, gt=0.0, le=60.0, help="no frame for this long: the camera-lost action"
    )
    camera_lost_action_ardupilot: Literal["BRAKE", "LOITER", "LAND"] = setting(
        "BRAKE", help="ArduCopter's mode when the camera is lost"
    )
    camera_lost_action_px4: Literal["HOLD", "LOITER", "LAND"] = setting(
        "LOITER",
        help="PX4: AUTO.LOITER, AUTO.LAND, or HOLD (stay in OFFBOARD at zero velocity; PX4"
        " has no BRAKE mode)",
    )
    reengage: bool = setting(
        False,
        help="after a pilot takeover, resume once the pilot switches back to GUIDED/OFFBOARD"
        " (a fresh switch observed afterwards; off: never again in this run)",
    )
    stop_hold_s: float = setting(
        0.5, ge=0.0, le=5.0, help="the stop path: zero velocity this long, then the hand-over"
    )
    stop_mode_ardupilot: Literal["BRAKE", "LOITER", "NONE"] = setting(
        "BRAKE", help="the stop path's hand-over: BRAKE (then LOITER once stopped), LOITER, NONE"
    )
    stop_mode_px4: Literal["LOITER", "NONE"] = setting(
        "LOITER", help="the stop path's hand-over: AUTO.LOITER (PX4's Hold) or NONE"
    )
    stall_handover_s: float = setting(
        2.0,
        gt=0.0,
        le=30.0,
        help="the loop's command stale this long (zero velocity streaming meanwhile): hand over",
    )
    frozen_camera_s: float = setting(
        0.2,
        gt=0.0,
        le=10.0,
        help="frames unchanged (within noise) this long while the vehicle moves: camera stale",
    )
    takeoff_height_margin_m: float = setting(
        0.5, gt=0.0, le=10.0, help="take-off: over the target height by this much aborts"
    )
    max_uncommanded_s: float = setting(
        1.5,
        gt=0.0,
        le=30.0,
        help="pre-flight: warn (refuse with --strict) when the autopilot's own setpoint"
        " timeout (GUID_TIMEOUT, COM_OF_LOSS_T) lets it fly on longer than this",
    )
    link_degraded_s: float = setting(
        1.5,
        gt=0.0,
        le=30.0,
        help="heartbeat this late: hold (zero velocity) while the link may still carry it",
    )


@dataclass(frozen=True)
class CompanionConfig(Section):
    setpoint_rate_hz: float = setting(
        10.0, ge=5.0, le=50.0, help="setpoints stream at this fixed rate"
    )
    status_interval_s: float = setting(1.0, gt=0.0, le=60.0, help="console status line")
    log_dir: str = setting("runs", help="per-flight logs go to LOG_DIR/fly-TIMESTAMP")
    mcap_log: bool = setting(True, help="every frame to flight.mcap (Foxglove) in the run folder")
    link: LinkConfig = setting(LinkConfig())
    failsafe: FailsafeConfig = setting(FailsafeConfig())
