"""The lockstep SITL flies the companion's own loop, as deployed: real MAVLink bytes both
ways, telemetry-only vehicle state, the rate window by the autopilot's boot time, sequence
numbers, deterministic run folders."""

import dataclasses
import math
import time

import pytest

from beesight.companion.loop.avoidance import AvoidanceLoop
from beesight.companion.loop.flight_log import FRONTAL_COLUMNS
from beesight.companion.mavlink.dialect import mavutil
from beesight.companion.mavlink.link import MavlinkLink
from beesight.companion.mission import Mission
from beesight.companion.settings import LinkConfig
from beesight.control.obstacle_map import MAX_CHECK_M
from beesight.sitl.flights.flight import LockstepFlight
from beesight.sitl.flights.lockstep import build_rig
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.runner import SitlRunner
from beesight.sitl.flights.sim import configure, run_sim
from beesight.sitl.world.files import load_world
from tests.sitl_helpers import hovering


def _cfg(world, latency="fixed", ms=2.5, **sitl):
    cfg = configure(None, world, None, None, 0)
    return dataclasses.replace(
        cfg,
        sitl=dataclasses.replace(cfg.sitl, compute_latency=latency, compute_latency_ms=ms, **sitl),
    )


def test_two_runs_with_one_seed_write_identical_frames_and_trajectory(tmp_path):
    cfg = _cfg("pillars")
    a, _ = run_sim(cfg, tmp_path / "a", duration_s=6.0, progress=False)
    b, _ = run_sim(cfg, tmp_path / "b", duration_s=6.0, progress=False)
    for name in ("frames.csv", "trajectory.csv"):
        text = (a / name).read_text()
        assert len(text.splitlines()) > 50, name
        assert text == (b / name).read_text(), f"{name} differs between two runs of one seed"
    rows = (a / "frames.csv").read_text().splitlines()
    header = rows[0].split(",")
    latency = header.index("latency_ms")
    assert header[latency - 2 : latency] == ["mode", "reason"]
    # the first frame may predate the loop's start (rendered during the take-off's last
    # interval); after it, every setpoint leaves the charged 2.5 ms after its frame
    assert all(r.split(",")[latency] == "2.5000" for r in rows[2:]), "the charged latency"
    # what the frontal stage decided from, per frame: the map's clearances within its check
    # range once it has measured (tests/flights/test_map_flights.py reads a hold from them)
    assert tuple(header[-len(FRONTAL_COLUMNS) :]) == FRONTAL_COLUMNS
    ev = [dict(zip(header, r.split(","), strict=True)) for r in rows[1:]]
    ahead = [float(e["ahead_m"]) for e in ev]
    assert min(ahead) >= 0.0
    sides = [float(e[k]) for e in ev for k in ("map_left_m", "map_right_m", "map_forward_m")]
    mapped = [v for v in sides if math.isfinite(v)]
    assert len(mapped) > len(sides) / 2 and all(0.0 <= v <= MAX_CHECK_M for v in mapped)
    assert {e["moving_side"] for e in ev} <= {"-1", "0", "1"}


def test_the_lockstep_flight_runs_the_companions_loop_over_mavlink_bytes():
    cfg = _cfg("straight_corridor")
    flight = LockstepFlight(cfg, load_world("straight_corridor"), 6.0)
    r = flight.run()
    loop = flight.mission.loop
    assert isinstance(loop, AvoidanceLoop), "the board's loop, not a copy"
    assert loop.link.transport.bytes_written > 1000, "setpoints went out as bytes"
    link = r.companion["link"]
    assert link["rx_packets"] > 300 and link["rx_lost"] == 0 and link["setpoints"] >= 55
    assert r.companion["failsafe_frames"] == {"engaged": len(r.frames)}
    ap = flight.runner.autopilot.counters
    # every one arrived, the stop path's zero velocity at the close too
    assert ap["rx_SET_POSITION_TARGET_LOCAL_NED"] == loop.link.counters["setpoints"]
    assert loop.link.counters["setpoints"] >= link["setpoints"] + 4, "the stop path's hold"
    # all from the mission's stream: the loop's, and zero velocity while hovering before it
    assert 0 <= link["setpoints"] - r.companion["setpoints_sent"] <= 20
    assert ap["setpoint_accepted"] > 0.9 * loop.setpoints_sent
    # the vehicle state the companion used is what telemetry said, not the truth
    assert loop.link.state.height_m == pytest.approx(1.5, abs=0.15)
    assert all(f.latency_ms == pytest.approx(2.5) for f in r.frames[1:])


def test_compute_latency_is_charged_to_simulated_time():
    slow = LockstepFlight(_cfg("straight_corridor", ms=50.0), load_world("straight_corridor"), 4)
    r = slow.run()
    assert all(f.latency_ms == pytest.approx(50.0) for f in r.frames[2:])
    measured = _cfg("straight_corridor", latency="measured")
    m = LockstepFlight(measured, load_world("straight_corridor"), 2.0)
    rm = m.run()
    lat = rm.companion["compute_latency"]
    assert lat["mode"] == "measured" and 0.0 < lat["measured_ms"] <= lat["charged_ms"]
    assert lat["charged_ms"] % 2.5 == pytest.approx(0.0, abs=1e-6), "whole physics steps"


def _seqs(tlog, src):
    log = mavutil.mavlink_connection(str(tlog), robust_parsing=True)
    out = []
    while (m := log.recv_match()) is not None:
        if m.get_type() != "BAD_DATA" and (m.get_srcSystem(), m.get_srcComponent()) == src:
            out.append(m.get_seq())
    return out


def _increments_mod_256(seqs):
    return len(seqs) > 300 and all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False))


def test_sequence_numbers_increment_both_ways_in_the_tlogs(tmp_path):
    run_sim(_cfg("straight_corridor"), tmp_path, duration_s=8.0, progress=False)
    for tlog in ("companion.tlog", "sim.tlog"):
        companion = _seqs(tmp_path / tlog, (1, 191))
        autopilot = _seqs(tmp_path / tlog, (1, 1))
        assert _increments_mod_256(autopilot), (tlog, autopilot[:10])
        assert len(companion) > 90 and all(
            (b - a) % 256 == 1 for a, b in zip(companion, companion[1:], strict=False)
        ), (tlog, companion[:10])
        assert len(set(companion)) == 256 or len(companion) < 256


def test_sequence_numbers_over_real_udp_sockets():
    """The companion's link and the SITL's server over loopback UDP, no lockstep."""
    cfg = configure(None, None, None, None, 0)
    port = free_port()
    runner = SitlRunner(load_world("straight_corridor"), cfg, urls=[f"udpin:127.0.0.1:{port}"])
    link = MavlinkLink.open(f"udpout:127.0.0.1:{port}", LinkConfig())
    rx = []
    original = link._handle
    link._handle = lambda m: (rx.append(m.get_seq()), original(m))[1]
    tx0 = link.mav.seq
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and len(rx) < 120:
        link.heartbeat(force=True)
        link.request_streams()
        for _ in range(10):
            runner.step()
        link.poll(block_s=0.01)
    assert (link.mav.seq - tx0) % 256 > 50, "our own seq advanced per packet"
    assert len(rx) >= 120 and all((b - a) % 256 == 1 for a, b in zip(rx, rx[1:], strict=False))
    link.close()
    runner.close()


YAW_RATE_RAD_S = 0.4  # 6.4 px a frame at the image centre: well within Lucas-Kanade's reach
ROTATIONAL_FLOW = YAW_RATE_RAD_S * 160.0 * 0.05  # x focal length (px) x gain: 3.2 of 0-10


class YawStep:
    """The configured controller's decisions, but hovering, with a yaw-rate step at
    ``t_step_s`` (a velocity setpoint with yaw rate: mask 0x05C7)."""

    def __init__(self, inner, t_step_s: float, yaw_rate_rad_s: float) -> None:
        self.inner, self.t_step_s, self.rate = inner, t_step_s, yaw_rate_rad_s

    def step(self, rf, t_s, height_m=None, **kw):
        d = self.inner.step(rf, t_s, height_m, **kw)
        sp = dataclasses.replace(
            d.setpoint,
            forward_m_s=0.0,
            right_m_s=0.0,
            yaw_rate_rad_s=self.rate if t_s >= self.t_step_s else 0.0,
        )
        return dataclasses.replace(d, setpoint=sp)

    def reset(self):
        self.inner.reset()


def _fly_yaw_step(window_shift_s: float = 0.0):
    """Hover in the corridor and step the yaw rate to YAW_RATE_RAD_S; the loop's frames."""
    cfg = _cfg("straight_corridor")
    rig, mission = hovering(cfg)
    t_step = rig.clock.now() + 2.0
    # the mission's stream and guard: one stream per vehicle
    loop = AvoidanceLoop(
        cfg, rig.link, rig.camera, print_status=False, stream=mission.stream, guard=mission.guard
    )
    loop.controller = YawStep(loop.controller, t_step, YAW_RATE_RAD_S)
    if window_shift_s:  # the fault the issue found: rates of another interval
        real = loop._frame_interval
        loop._frame_interval = lambda f: real(
            dataclasses.replace(f, timestamp_s=f.timestamp_s - window_shift_s)
        )
    events = []
    loop.listeners.append(events.append)
    loop.run(duration_s=4.0)
    mission.close()
    rig.runner.close()
    return t_step, events


def _worst_flow_after_step(t_step, events) -> float:
    """The largest derotated L/M/R flow (0-10) from the step to 1 s after it."""
    at_step = [e for e in events if t_step - 0.05 <= e.capture_s <= t_step + 1.0]
    assert len(at_step) >= 9
    return max(
        max(e.region_flow.left.scaled, e.region_flow.middle.scaled, e.region_flow.right.scaled)
        for e in at_step
    )


def test_derotation_holds_through_a_yaw_rate_step():
    """Bound: under 20% of the flow the rotation alone makes (measured: ~5%, 0.15 of 3.2)."""
    t_step, events = _fly_yaw_step()
    worst = _worst_flow_after_step(t_step, events)
    # derotated with the mean rates of each frame interval: what remains is tracking noise
    # and the hover's drift, under a fifth of the flow the rotation itself makes
    assert worst < 0.2 * ROTATIONAL_FLOW, worst


def test_rates_of_the_wrong_interval_fail_the_yaw_step_bound():
    """The same flight with the rate window one frame late (the fault the issue reported)
    leaves rotation in the flow at the step (measured: 2.3 of 3.2): the bound above fails."""
    t_step, events = _fly_yaw_step(window_shift_s=0.1)
    assert _worst_flow_after_step(t_step, events) > 0.2 * ROTATIONAL_FLOW


def test_the_sitl_can_take_over_at_the_goal_and_the_companion_stops():
    """``beesight sitl --at-goal loiter`` (used by ``sim --processes``): at the goal the SITL
    switches the autopilot to LOITER as a safety pilot would; the companion sees the pilot
    take over at the next heartbeat and stops commanding."""
    from beesight.sitl.autopilot.ardupilot import COPTER_MODES
    from beesight.sitl.world.model import Goal

    cfg = _cfg("straight_corridor")
    world = dataclasses.replace(
        load_world("straight_corridor"), goal=Goal(center_ne_m=(4.0, 0.0), radius_m=1.0)
    )
    rig = build_rig(cfg, world)
    runner = rig.runner
    runner.on_goal = lambda: runner.take_over("LOITER", "goal reached")
    runner.stop_at_collision = False
    mission = Mission(rig.link, rig.camera, cfg, print_status=False, write_logs=False)
    mission.wait_ready()
    mission.set_mode("GUIDED")
    mission.arm()
    mission.takeoff(1.5)
    received = []
    handle = runner.autopilot.handle
    runner.autopilot.handle = lambda m: (received.append((runner.time_s, m.get_type())), handle(m))
    reason = mission.avoid(seconds=8.0)
    assert reason.value == "pilot_took_over", "the loop ends when the pilot takes over"
    assert mission.guard.took_over and not mission.guard.ours()
    assert runner.goal_reached_s is not None
    assert runner.autopilot.mode == COPTER_MODES["LOITER"]
    assert mission.loop.assessment.reason.value == "not_guided", "silent: not ours to command"
    late = [
        t
        for t, kind in received
        if kind == "SET_POSITION_TARGET_LOCAL_NED" and t > runner.goal_reached_s + 1.0 + 0.15
    ]
    assert not late, "no setpoint later than the next heartbeat and one period"
    rig.clock.sleep(0.1)  # what the loop sent as it ended reaches the autopilot
    texts = [m for _, m in received if m == "STATUSTEXT"]
    assert texts, "the companion announced it stopped"
    mission.close()
    runner.close()
