"""The vehicle guard as a pure-ish object over a fake link: whose vehicle it is, the pilot's
priority, the stop path's order, the send-point bounds, frame timing, the frozen camera,
the pre-flight assessment and the run folders."""

import math
from collections import Counter

import numpy as np
import pytest

from beesight.companion.loop.frame_timing import FrameTiming, FrozenDetector, capture_time_s
from beesight.companion.loop.guard import (
    PilotTookOver,
    SetpointLimits,
    StopRequested,
    VehicleGuard,
)
from beesight.companion.mavlink.autopilot_state import AutopilotState
from beesight.companion.mavlink.modes import (
    ARDUCOPTER_MODES,
    ENGAGED_MODES,
    Autopilot,
    Mode,
    mode_name,
    mode_numbers,
)
from beesight.companion.mission.preflight import assess_failsafes
from beesight.companion.mission.run_dir import open_run_dir
from beesight.companion.settings import FailsafeConfig
from beesight.control.types import VelocitySetpoint


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep(self, s):
        self.t += s


class FakeLink:
    """A link whose autopilot obeys mode changes at once (and says so by heartbeat)."""

    def __init__(self, clock, kind=Autopilot.ARDUPILOT):
        self.clock = clock
        self.state = AutopilotState(kind=kind)
        self.heartbeat_listeners = []
        self.counters = Counter()
        self.modes_set = []
        self.sent = []

    def beat(self, mode, armed=True):
        st = self.state
        st.mode, st.armed, st.last_heartbeat_s = mode, armed, self.clock.now()
        for fn in self.heartbeat_listeners:
            fn(st)

    def set_mode(self, name, wait=True):
        self.modes_set.append(name)
        self.beat(name, self.state.armed)
        return 0

    def poll(self, block_s=0.0):
        self.clock.t += block_s or 0.01

    def statustext(self, text):
        pass


class FakeStream:
    def __init__(self, link):
        self.link, self.command = link, "unset"

    def set(self, command, send_now=False):
        self.command = command
        if send_now:
            self.link.sent.append(command)


def guard_on(link, **cfg):
    g = VehicleGuard(link, FailsafeConfig(**cfg), SetpointLimits(2.0, 1.0, 0.6))
    g.stream = FakeStream(link)
    return g


def test_a_pilot_takeover_is_latched_for_the_run():
    link = FakeLink(FakeClock())
    g = guard_on(link)
    link.beat("STABILIZE", armed=False)
    g.engage_by_command()
    link.beat("GUIDED")
    assert g.ours()
    link.beat("LOITER")  # the pilot
    assert g.took_over and not g.ours()
    link.beat("GUIDED")  # a ground station's "fly here" click: not ours again
    assert not g.ours()
    assert not link.may_change_mode() and not link.may_move()
    with pytest.raises(PilotTookOver):
        g.require("land")
    with pytest.raises(PilotTookOver):
        g.engage_by_command()


def test_with_reengage_only_a_fresh_switch_back_engages():
    link = FakeLink(FakeClock())
    g = guard_on(link, reengage=True)
    g.engage_by_command()
    link.beat("GUIDED")
    link.beat("LOITER")
    assert not g.ours()
    link.beat("GUIDED")
    assert g.ours()


def test_the_companion_switching_to_guided_from_an_armed_mode_is_no_takeover():
    link = FakeLink(FakeClock())
    g = guard_on(link)
    link.beat("LOITER")
    g.engage_by_command()
    link.beat("LOITER")  # the old mode's heartbeat, before the switch shows
    link.beat("GUIDED")
    assert g.ours() and not g.took_over


def test_an_unfinished_previous_run_waits_for_a_fresh_engagement():
    link = FakeLink(FakeClock())
    g = VehicleGuard(link, FailsafeConfig(), SetpointLimits(2, 1, 1), require_transition=True)
    link.beat("GUIDED")  # flying in GUIDED from before the restart
    assert not g.ours()
    link.beat("LOITER")
    link.beat("GUIDED")  # the pilot engages
    assert g.ours()


def test_the_stop_path_holds_zero_then_hands_over_brake_then_loiter_once():
    clock = FakeClock()
    link = FakeLink(clock)
    g = guard_on(link, stop_hold_s=0.5)
    g.engage_by_command()
    link.beat("GUIDED")
    g.stop("test", clock)
    assert link.sent and link.sent[0] == VelocitySetpoint.stop(0.0)
    assert clock.t >= 0.5
    assert link.modes_set == ["BRAKE", "LOITER"]
    assert g.handed_over and not g.took_over  # its own mode changes are no takeover
    g.stop("again", clock)
    assert link.modes_set == ["BRAKE", "LOITER"]


def test_the_stop_path_sends_nothing_to_a_vehicle_not_ours():
    clock = FakeClock()
    link = FakeLink(clock)
    g = guard_on(link)
    g.engage_by_command()
    link.beat("GUIDED")
    link.beat("LOITER")
    g.stop("after the takeover", clock)
    assert link.sent == [] and link.modes_set == []


def test_px4_hands_over_to_its_hold():
    clock = FakeClock()
    link = FakeLink(clock, Autopilot.PX4)
    g = guard_on(link)
    g.engage_by_command()
    link.beat("OFFBOARD")
    g.stop("test", clock)
    assert link.modes_set == ["LOITER"]


def test_a_stop_request_raises_from_every_check_but_not_while_stopping():
    link = FakeLink(FakeClock())
    g = guard_on(link)
    g.check()
    g.request_stop("signal SIGTERM")
    with pytest.raises(StopRequested):
        link.interrupt()
    g._stopping = True
    g.check()


@pytest.mark.parametrize(
    "sp",
    [
        VelocitySetpoint(math.nan, 0, 0, 0, 0),
        VelocitySetpoint(0, math.inf, 0, 0, 0),
        VelocitySetpoint(3.0, 0, 0, 0, 0),
        VelocitySetpoint(0, 0, 1.5, 0, 0),
        VelocitySetpoint(0, 0, 0, 2.0, 0),
    ],
)
def test_a_bad_setpoint_becomes_a_stop_at_the_send_point(sp):
    link = FakeLink(FakeClock())
    g = guard_on(link)
    assert g.validated(sp) == VelocitySetpoint.stop(0)
    assert link.counters["setpoint_refused"] == 1
    good = VelocitySetpoint(1.0, -0.5, 0.2, 0.1, 0)
    assert g.validated(good) is good


def test_a_camera_at_three_times_the_rate_is_decimated_not_bursts():
    t = FrameTiming(10.0, 300.0)
    kinds = [t.classify(i / 30.0) for i in range(60)]
    assert kinds.count("burst") <= 3  # judged by the configured period until measured
    assert 18 <= kinds.count("process") <= 21  # 10 fps of a 30 fps source over 2 s
    assert abs(t.measured_period_s - 1 / 30) < 1e-3


def test_a_late_frame_at_the_configured_rate_is_jitter_not_a_frame_too_many():
    """10 fps with one frame 35 ms late: the next, on time, comes 65 ms after it, and is
    processed (decimating it would drop a frame of a camera that is not too fast, and a
    recording would no longer match the frames flown)."""
    t = FrameTiming(10.0, 300.0)
    times = [0.1 * i for i in range(10)]
    times[5] += 0.035
    kinds = [t.classify(s) for s in times]
    assert kinds == ["process"] * 10


def test_a_draining_buffer_is_a_burst_and_a_slow_source_widens_the_stale_limit():
    t = FrameTiming(10.0, 300.0)
    for i in range(5):
        t.classify(i * 0.1)
    assert t.classify(0.401) == "burst"
    slow = FrameTiming(10.0, 300.0)
    for i in range(6):
        slow.classify(i * 0.2)
    assert slow.stale_limit_s == pytest.approx(0.5)


def test_frozen_only_while_moving_and_unchanged():
    rng = np.random.default_rng(1)
    scene = rng.integers(0, 255, (200, 320, 3), dtype=np.uint8)
    d = FrozenDetector(0.5)
    for i in range(10):  # hovering before a still scene: not frozen
        assert not d.update(scene, i * 0.1, 0.0)
    states = [d.update(scene, 1.0 + i * 0.1, 1.0) for i in range(8)]
    assert not states[0] and states[-1]
    moving = np.roll(scene, 20, axis=1)
    assert not d.update(moving, 2.0, 1.0)
    black = np.zeros_like(scene)  # featureless: the low-confidence hold's, not frozen
    assert not any(d.update(black, 2.1 + 0.1 * i, 1.0) for i in range(10))


def test_capture_times_are_used_only_when_plausible():
    assert capture_time_s(9_950.0, 10.0) == pytest.approx(9.95)
    assert capture_time_s(0.0, 10.0) == 10.0  # no buffer time
    assert capture_time_s(10_500.0, 10.0) == 10.0  # after its arrival


def test_preflight_flags_long_autopilot_timeouts():
    ok = assess_failsafes(Autopilot.ARDUPILOT, {"GUID_TIMEOUT": 1.0}, 1.5)
    assert all(f.ok for f in ok)
    bad = assess_failsafes(Autopilot.ARDUPILOT, {"GUID_TIMEOUT": 3.0}, 1.5)
    assert not bad[0].ok and "GUID_TIMEOUT = 3 s" in bad[0].text
    px4 = assess_failsafes(Autopilot.PX4, {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0}, 1.5)
    assert [f.ok for f in px4] == [True, False]
    missing = assess_failsafes(Autopilot.PX4, {"COM_OF_LOSS_T": None}, 1.5)
    assert not missing[0].ok


def test_run_folders_are_never_overwritten_and_an_unfinished_one_is_reported(tmp_path):
    first = open_run_dir(None, tmp_path)
    assert (tmp_path / "current").resolve() == first.path.resolve()
    (first.path / "companion.log").write_text("crashed run")
    second = open_run_dir(None, tmp_path)  # the first never finished (kill -9)
    assert second.path != first.path
    assert second.previous_unfinished == first.path.resolve()
    assert (first.path / "companion.log").read_text() == "crashed run"
    second.finish("close")
    third = open_run_dir(None, tmp_path)
    assert third.previous_unfinished is None
    explicit = open_run_dir(tmp_path / "mine", tmp_path)
    (explicit.path / "x").write_text("kept")
    again = open_run_dir(tmp_path / "mine", tmp_path)
    assert again.path.name == "mine-1" and (explicit.path / "x").exists()


def test_mode_names_are_known():
    assert {"BRAKE", "LOITER", "GUIDED"} <= set(ARDUCOPTER_MODES)


@pytest.mark.parametrize("kind", [Autopilot.ARDUPILOT, Autopilot.PX4])
def test_each_mode_name_goes_to_its_numbers_and_back(kind):
    """One table per autopilot: what a heartbeat says is what DO_SET_MODE sends."""
    for mode in Mode:
        numbers = mode_numbers(kind, mode)
        if numbers is None or mode is Mode.AUTO:
            continue
        main, sub = (*numbers, 0)[:2]
        custom = main if kind is Autopilot.ARDUPILOT else main << 16 | sub << 24
        assert mode_name(kind, custom) is mode
    assert mode_numbers(Autopilot.PX4, Mode.LOITER) == (4, 3)  # AUTO.LOITER, PX4's Hold
    assert mode_numbers(Autopilot.PX4, Mode.BRAKE) is None  # an ArduCopter mode only
    assert mode_numbers(Autopilot.ARDUPILOT, "OFFBOARD") is None
    assert Autopilot.PX4.engaged_mode == "OFFBOARD" and Mode.GUIDED in ENGAGED_MODES
