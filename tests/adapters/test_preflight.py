"""Pre-flight checks against the simulated autopilots over real MAVLink bytes: the
parameters are asked for by name (PARAM_REQUEST_READ), PX4's INT32 decoded from its bytes."""

import dataclasses

import pytest

from beesight.companion.mission import Mission, MissionError
from beesight.sitl.flights.lockstep import build_rig
from beesight.sitl.flights.sim import configure
from beesight.sitl.world.files import load_world


def _mission(autopilot, loss_action="POSCTL", **failsafe):
    cfg = configure(None, "straight_corridor", None, None, 0, autopilot)
    cfg = dataclasses.replace(
        cfg, sitl=dataclasses.replace(cfg.sitl, px4_offboard_loss_action=loss_action)
    )
    cfg = dataclasses.replace(
        cfg,
        companion=dataclasses.replace(
            cfg.companion, failsafe=dataclasses.replace(cfg.companion.failsafe, **failsafe)
        ),
    )
    rig = build_rig(cfg, load_world("straight_corridor"))
    return rig, Mission(rig.link, rig.camera, cfg, print_status=False, write_logs=False)


def test_arducopter_guid_timeout_is_read_and_flagged():
    rig, m = _mission("ardupilot")
    try:
        findings = m.preflight()
        assert [f.ok for f in findings] == [False]
        assert "GUID_TIMEOUT = 3 s" in findings[0].text
        with pytest.raises(MissionError, match="GUID_TIMEOUT"):
            m.preflight(strict=True)
    finally:
        m.close()
        rig.runner.close()
    rig, m = _mission("ardupilot", max_uncommanded_s=3.0)
    try:
        assert all(f.ok for f in m.preflight(strict=True))
    finally:
        m.close()
        rig.runner.close()


def test_px4_offboard_loss_parameters_are_read_bytewise():
    rig, m = _mission("px4")
    try:
        findings = {f.text.split(" =")[0]: f for f in m.preflight()}
        assert findings["COM_OF_LOSS_T"].ok and "= 1 s" in findings["COM_OF_LOSS_T"].text
        # the simulated PX4 defaults to COM_OBL_RC_ACT 0 (Position): it needs a pilot
        assert not findings["COM_OBL_RC_ACT"].ok and "= 0" in findings["COM_OBL_RC_ACT"].text
    finally:
        m.close()
        rig.runner.close()


def test_px4_hold_on_offboard_loss_reads_as_safe():
    """COM_OBL_RC_ACT = 5 travels as the bytes of the int in the float field: read as a float
    it would be 7e-45, i.e. 0 (Position)."""
    rig, m = _mission("px4", loss_action="LOITER")
    try:
        assert all(f.ok for f in m.preflight(strict=True))
    finally:
        m.close()
        rig.runner.close()
