"""Fault injection by real proxies between the processes."""

import socket
import subprocess
import threading
import time

import pytest

from beesight.sitl.bench.faults import FAULTS, Track, Verdict, failures, run_cell, verdict
from beesight.sitl.faults import LinkFaults, UdpFaultProxy
from beesight.sitl.flights.journal import FlightJournal, read_journal
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.processes import sitl_command


def _through_proxy(faults: LinkFaults, n: int = 400):
    """Sends ``n`` numbered datagrams through a proxy while a thread reads them at the far end
    (so the receiver's socket buffer never overflows and loses any itself)."""
    echo = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    echo.bind(("127.0.0.1", 0))
    echo.settimeout(0.05)
    echo.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    proxy = UdpFaultProxy(echo.getsockname(), faults, seed=4)
    got, delays, sent_at, done = [], [], {}, threading.Event()

    def receive():
        while not done.is_set():
            try:
                data, _ = echo.recvfrom(64)
            except TimeoutError:
                continue
            i = int.from_bytes(data, "big")
            got.append(i)
            delays.append(time.monotonic() - sent_at[i])

    reader = threading.Thread(target=receive)
    reader.start()
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i in range(n):
        sent_at[i] = time.monotonic()
        client.sendto(i.to_bytes(4, "big"), ("127.0.0.1", proxy.port))
        time.sleep(0.001)
    time.sleep(0.5)  # the last ones' latency
    proxy.close()
    done.set()
    reader.join()
    echo.close()
    client.close()
    return proxy.counts, got, delays


def test_udp_proxy_drops_delays_and_duplicates_as_configured():
    counts, got, delays = _through_proxy(LinkFaults(loss=0.3, latency_s=0.05, duplicate=0.1))
    assert counts["received"] == 400, "the proxy saw every datagram sent"
    assert 0.22 < counts["dropped"] / 400 < 0.38, counts
    # everything the proxy forwarded arrived: the loss is the proxy's, not a socket's
    assert len(got) == counts["forwarded"] == 400 - counts["dropped"] + counts["duplicated"]
    assert counts["duplicated"] > 0 and len(got) > len(set(got)), "some duplicated"
    assert min(delays) >= 0.045, "latency applied"


def test_udp_proxy_without_faults_loses_nothing():
    """The control case: with no loss configured every datagram arrives, once, in order."""
    counts, got, _ = _through_proxy(LinkFaults())
    assert counts == {"received": 400, "forwarded": 400, "dropped": 0, "duplicated": 0}
    assert got == list(range(400))


def test_the_sitl_journal_survives_a_kill(tmp_path):
    """A SIGKILLed SITL (the fault matrix's autopilot restart) leaves its trajectory up to the
    last second and its events, so the matrix can still say what happened to the vehicle."""
    proc = subprocess.Popen(
        sitl_command("straight_corridor", free_port(), free_port(socket.SOCK_STREAM), tmp_path),
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        proc.stdout.readline()
        time.sleep(2.5)
    finally:
        proc.kill()
        proc.wait()
    assert not (tmp_path / "sitl_summary.json").exists(), "killed: no summary written"
    j = read_journal(tmp_path)
    assert j.of("start") and j.of("start")[0]["world"] == "straight_corridor"
    assert len(j.trajectory) >= 10, "at least a second of trajectory"
    assert j.trajectory[0]["t_s"] < 0.1


def test_a_collision_is_journalled_as_it_happens(tmp_path):
    journal = FlightJournal(tmp_path)
    journal.event("start", 0.0, world="w")
    journal.event("collision", 3.2, label="pillar 4", position_ned_m=[1.0, 2.0, -1.5])
    # no close(): as a killed process leaves it; and a torn last line is skipped
    with open(tmp_path / "events.jsonl", "a") as fh:
        fh.write('{"event": "goal", "t_')
    track = Track.read([tmp_path])
    assert [c["label"] for c in track.collisions] == ["pillar 4"] and not track.goal
    row = {"collided": True, "collisions": ["pillar 4@3.2s"], "exit": "ok", "flown_m": 9.0}
    row |= {"time_to_safe_s": 0.3, "recovered": True, "setpoints_after_restart": None}
    fault = next(f for f in FAULTS if f.name == "link_outage_4s")
    assert failures(fault, row) == ["collided pillar 4@3.2s"]
    assert verdict(fault, ["x"]) is Verdict.FAIL


@pytest.mark.parametrize("name", ["link_outage_4s", "black_frames_3s"])
def test_fault_cells_end_safe_and_recover(tmp_path, name):
    fault = next(f for f in FAULTS if f.name == name)
    row = run_cell(fault, "straight_corridor", 15.0, tmp_path)
    assert row["collided"] is False and row["exit"] == "ok", row
    assert row["time_to_safe_s"] is not None, "reached a safe state"
    limit = 3.0 + 0.5 if name.startswith("link") else 0.5  # heartbeat timeout / next frame
    assert row["time_to_safe_s"] <= limit, row
    assert row["recovered"] is True, row
    assert row["verdict"] == "pass", row
    if name.startswith("link"):  # the failsafe's own states, from its typed journal
        states = row["states"]
        assert states[:2] == ["link_degraded", "link_lost"] and states[-1] == "engaged", row


def test_autopilot_restart_is_never_commanded_while_disarmed(tmp_path):
    fault = next(f for f in FAULTS if f.name == "autopilot_restart")
    row = run_cell(fault, "straight_corridor", 14.0, tmp_path)
    assert row["exit"] == "ok" and row["collided"] is False, row
    assert row["setpoints_after_restart"] == 0, row
    assert row["attitude_hz_after_restart"] == 50.0, "streams asked for again after the boot"
    assert row["time_to_safe_s"] is not None and 0.0 <= row["time_to_safe_s"] <= 3.5
    assert row["verdict"] == "pass", row


def test_the_matrix_can_say_no(tmp_path):
    """The companion SIGKILLed mid-flight: its last setpoint stands until the autopilot's
    GUID_TIMEOUT (3 s), so the vehicle flies on with nothing watching. The cell is judged from
    the SITL's records and must come out failed."""
    fault = next(f for f in FAULTS if f.name == "companion_killed")
    row = run_cell(fault, "pillars", 24.0, tmp_path)
    assert row["killed_mid_sidestep"] is True, row
    assert Verdict(row["verdict"]) is Verdict.FAIL_EXPECTED, row
    assert row["uncommanded_m"] > 1.0 and 2.5 <= row["time_to_safe_s"] <= 4.5, row
