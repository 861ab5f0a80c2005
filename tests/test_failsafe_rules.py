"""The companion's failsafe rules as pure functions, in their order."""

import math

import pytest

from companion.failsafe import Action, Engagement, Inputs, Reason, assess
from companion.settings import FailsafeConfig

CFG = FailsafeConfig()


def x(**kw):
    base = dict(
        heartbeat_age_s=0.2,
        armed=True,
        engaged_mode=True,
        frame_age_s=0.05,
        camera_alive=True,
        seen_frame=True,
    )
    base.update(kw)
    return Inputs(**base)


@pytest.mark.parametrize(
    ("inputs", "reason", "action"),
    [
        (x(), Reason.ENGAGED, Action.SEND_SETPOINT),
        (x(heartbeat_age_s=3.5), Reason.LINK_LOST, Action.SILENT),
        (x(heartbeat_age_s=2.0), Reason.LINK_DEGRADED, Action.SEND_STOP),
        (x(armed=False), Reason.NOT_ARMED, Action.SILENT),
        (x(engaged_mode=False), Reason.NOT_GUIDED, Action.SILENT),
        (x(frame_age_s=0.5), Reason.STALE_FRAME, Action.SEND_STOP),
        (x(frame_age_s=2.5), Reason.CAMERA_LOST, Action.SWITCH_MODE),
        (x(camera_alive=False), Reason.CAMERA_LOST, Action.SWITCH_MODE),
        (x(seen_frame=False, frame_age_s=math.inf), Reason.NO_FRAME_YET, Action.SEND_STOP),
        (x(heartbeat_age_s=3.5, armed=False), Reason.LINK_LOST, Action.SILENT),
        (x(heartbeat_age_s=2.0, engaged_mode=False), Reason.NOT_GUIDED, Action.SILENT),
    ],
)
def test_rules(inputs, reason, action):
    a = assess(inputs, CFG, 3.0, locked_out=False, camera_action_done=False)
    assert (a.reason, a.action) == (reason, action)


def test_camera_lost_switches_mode_once():
    a = assess(x(frame_age_s=2.5), CFG, 3.0, locked_out=False, camera_action_done=True)
    assert a.action is Action.SILENT


def test_pilot_takeover_locks_out_unless_reengage():
    e = Engagement(reengage=False)
    assert not e.update(True, True)
    assert e.update(True, False) and e.locked_out
    a = assess(x(), CFG, 3.0, locked_out=e.locked_out, camera_action_done=False)
    assert a.reason is Reason.PILOT_TOOK_OVER and a.action is Action.SILENT
    again = Engagement(reengage=True)
    again.update(True, True)
    assert again.update(True, False) and not again.locked_out


def test_derotation_gets_the_mean_rates_since_the_last_frame():
    from companion.link import AutopilotState
    from vision.types import BodyRates

    st = AutopilotState()
    assert st.take_mean_rates() is None
    for p in (0.0, 0.2, 0.4):  # three ATTITUDE messages between two frames
        st.add_rates(BodyRates(p, -p, 0.1))
    mean = st.take_mean_rates()
    assert (mean.roll_rad_s, mean.pitch_rad_s) == pytest.approx((0.2, -0.2))
    assert st.take_mean_rates() == st.rates, "none since: the latest"
