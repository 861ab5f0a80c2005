"""The companion's failsafe rules as pure functions, in their order."""

import math

import numpy as np
import pytest

from beesight.companion.loop.failsafe import Action, Inputs, Reason, assess
from beesight.companion.settings import FailsafeConfig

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
        (x(heartbeat_age_s=1.7), Reason.LINK_DEGRADED, Action.SEND_STOP),
        (x(heartbeat_age_s=2.0), Reason.LINK_DEGRADED, Action.SILENT),  # stops sent: quiet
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


def test_a_takeover_and_a_handover_are_silent_and_an_unengaged_vehicle_too():
    for kw, reason in (
        ({"locked_out": True}, Reason.PILOT_TOOK_OVER),
        ({"locked_out": False, "handed_over": True}, Reason.HANDED_OVER),
        ({"locked_out": False, "engaged": False}, Reason.NOT_ENGAGED),
    ):
        a = assess(x(), CFG, 3.0, camera_action_done=False, **kw)
        assert (a.reason, a.action) == (reason, Action.SILENT)


def test_derotation_gets_the_mean_rates_over_the_frame_interval_by_boot_time():
    from beesight.companion.mavlink.autopilot_state import AutopilotState
    from beesight.vision.types import BodyRates

    st = AutopilotState()
    assert st.mean_rates(0.0, 0.1) is None, "no ATTITUDE yet"
    # ATTITUDE at 50 Hz: roll rate 0 until t = 0.10 s, then a step to 1 rad/s
    for k in range(16):
        t = 0.02 * k
        st.add_rates(t, BodyRates(1.0 if t > 0.1 + 1e-9 else 0.0, 0.0, 0.1))
    before = st.mean_rates(0.0, 0.1)
    after = st.mean_rates(0.2, 0.3)
    across = st.mean_rates(0.1, 0.2)
    assert before.roll_rad_s == pytest.approx(0.0)
    assert after.roll_rad_s == pytest.approx(1.0)
    # linear between samples: 0 at 0.10, 1 at 0.12 -> the mean over [0.1, 0.2] is 0.9
    assert across.roll_rad_s == pytest.approx(0.9)
    assert across.yaw_rad_s == pytest.approx(0.1)
    assert st.mean_rates(0.5, 0.6).roll_rad_s == pytest.approx(1.0), "held past the last"


def test_the_flow_gets_the_mean_velocity_over_the_frame_interval_by_boot_time():
    """Braking from 1 m/s at 1 m/s^2: the velocity a frame's flow measures is the mean over
    its interval, not the latest estimate (0.1 m/s lower, which read everything ~10% near)."""
    from beesight.companion.mavlink.autopilot_state import AutopilotState

    st = AutopilotState()
    for k in range(11):  # LOCAL_POSITION_NED at 20 Hz, braking north at 1 m/s^2
        t = 0.05 * k
        st.on_local_position((t, 0.0, -1.5), (1.0 - t, 0.0, 0.0), now_s=t, boot_s=t)
    st.yaw_rad = 0.0
    assert st.body_velocity_m_s()[0] == pytest.approx(0.5), "the latest"
    fwd, right, down = st.body_velocity_m_s(0.4, 0.5)
    assert fwd == pytest.approx(0.55) and right == pytest.approx(0.0)
    st.yaw_rad = math.pi / 2  # facing east: the north velocity is to the left
    assert st.body_velocity_m_s(0.4, 0.5)[1] == pytest.approx(-0.55)
    st.on_local_position((0.0, 0.0, -1.5), (0.0, 0.0, 0.0), now_s=9.0, boot_s=0.01)
    assert len(st.velocity_history) == 1, "boot time went back: a reboot starts afresh"


def test_a_reboot_restarts_the_rate_history_and_the_boot_clock():
    from beesight.companion.mavlink.autopilot_state import AutopilotState, BootTime
    from beesight.vision.types import BodyRates

    st = AutopilotState()
    st.add_rates(100.0, BodyRates(1.0, 0.0, 0.0))
    st.add_rates(0.5, BodyRates(0.0, 0.0, 0.0))  # boot time went back: a reboot
    assert len(st.rate_history) == 1
    bt = BootTime()
    bt.observe(10.0, 1010.004)
    bt.observe(10.02, 1010.021)  # less delayed: the offset follows the smallest
    assert bt.to_boot_s(1010.1) == pytest.approx(10.1 - 0.001)
    bt.observe(0.1, 1020.2)  # rebooted
    assert bt.reboots == 1 and bt.to_boot_s(1020.3) == pytest.approx(0.2)


def test_the_interval_mean_is_the_integral_of_the_linear_interpolation():
    """Reference: numpy's interpolation integrated on a fine grid (held beyond the ends)."""
    from beesight.companion.mavlink.autopilot_state import mean_over_interval

    rng = np.random.default_rng(4)
    for _ in range(200):
        ts = np.sort(rng.uniform(0.0, 1.0, rng.integers(1, 12)))
        samples = [(t, *rng.uniform(-1.0, 1.0, 3)) for t in ts]
        t0 = rng.uniform(-0.2, 1.0)
        t1 = t0 + rng.uniform(0.01, 0.5)
        grid = np.linspace(t0, t1, 20001)
        ref = [
            np.trapezoid(np.interp(grid, ts, [p[k] for p in samples]), grid) / (t1 - t0)
            for k in (1, 2, 3)
        ]
        np.testing.assert_allclose(mean_over_interval(samples, t0, t1), ref, atol=1e-6)


def test_px4_hold_on_camera_lost_streams_zero_velocity_and_switches_no_mode():
    lost = x(camera_alive=False)
    a = assess(lost, CFG, 3.0, locked_out=False, camera_action_done=False)
    assert a.reason is Reason.CAMERA_LOST and a.action is Action.SWITCH_MODE
    h = assess(lost, CFG, 3.0, locked_out=False, camera_action_done=False, hold_on_camera_lost=True)
    assert h.reason is Reason.CAMERA_LOST and h.action is Action.SEND_STOP
