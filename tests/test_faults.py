"""Fault injection by real proxies between the processes."""

import socket
import time

import pytest

from sitl.bench_faults import FAULTS, run_cell
from sitl.faults import LinkFaults, UdpFaultProxy


def test_udp_proxy_drops_delays_and_duplicates_as_configured():
    echo = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    echo.bind(("127.0.0.1", 0))
    echo.settimeout(0.01)
    proxy = UdpFaultProxy(
        echo.getsockname(), LinkFaults(loss=0.3, latency_s=0.05, duplicate=0.1), seed=4
    )
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent_at = {}
    for i in range(400):
        sent_at[i] = time.monotonic()
        client.sendto(i.to_bytes(4, "big"), ("127.0.0.1", proxy.port))
        time.sleep(0.001)
    got, delays = [], []
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        try:
            data, _ = echo.recvfrom(64)
        except TimeoutError:
            continue
        i = int.from_bytes(data, "big")
        got.append(i)
        delays.append(time.monotonic() - sent_at[i])
    proxy.close()
    unique = set(got)
    assert 0.6 < len(unique) / 400 < 0.8, "about 30% lost"
    assert len(got) > len(unique), "some duplicated"
    assert min(delays) >= 0.045, "latency applied"


@pytest.mark.parametrize("name", ["link_outage_4s", "black_frames_3s"])
def test_fault_cells_end_safe_and_recover(tmp_path, name):
    fault = next(f for f in FAULTS if f.name == name)
    row = run_cell(fault, "straight_corridor", 15.0, tmp_path)
    assert row["collided"] is False and row["exit"] == "ok", row
    assert row["time_to_safe_s"] is not None, "reached a safe state"
    limit = 3.0 + 0.5 if name.startswith("link") else 0.5  # heartbeat timeout / next frame
    assert row["time_to_safe_s"] <= limit, row
    assert row["recovered"] is True, row


def test_autopilot_restart_is_never_commanded_while_disarmed(tmp_path):
    fault = next(f for f in FAULTS if f.name == "autopilot_restart")
    row = run_cell(fault, "straight_corridor", 14.0, tmp_path)
    assert row["exit"] == "ok" and row["collided"] is False, row
    assert row["setpoints_after_restart"] == 0, row
    assert row["attitude_hz_after_restart"] == 50.0, "streams asked for again after the boot"
    assert row["time_to_safe_s"] is not None and row["time_to_safe_s"] <= 3.5
