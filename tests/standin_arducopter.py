#!/usr/bin/env python3
"""A stand-in ArduCopter SITL, written for the tests: started like the real binary
(``--model JSON:127.0.0.1 -I N --speedup S --home ... --defaults FILES``), it speaks the real
wire protocols a real one does: ArduPilot's JSON physics interface as its SIM_JSON.cpp does
(a servo packet per physics step to UDP 9002 + 10 N, blocking for each answer: no answer, no
time; ``SIM_RATE_HZ`` from the defaults as the frame rate) and MAVLink 2 on TCP 5760 + 10 N.
The autopilot inside is the harness's own simulated ArduCopter personality; its physics are
the harness's, across the JSON wire, exactly where a real ArduCopter SITL has them. So
``beesight sim --firmware ardupilot --binary tests/standin_arducopter.py`` runs the whole
firmware-in-the-loop flight (processes, ports, lockstep, restart) without a real binary."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from beesight.sitl.autopilot.ardupilot import SimAutopilot
from beesight.sitl.autopilot.mavlink_server import MavlinkServer
from beesight.sitl.firmware.json_client import JsonPhysicsClient
from beesight.sitl.firmware.launch import read_params
from beesight.sitl.vehicle.simulated import SimVehicle

AUTOPILOT_PERIOD_S = 0.01  # the personality's logic and telemetry at 100 Hz


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="standin_arducopter")
    ap.add_argument("--model", required=True, help="JSON:HOST (only the JSON backend)")
    ap.add_argument("-I", "--instance", type=int, default=0)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--home", default="")
    ap.add_argument("--defaults", default="")
    ap.add_argument("--serial0", default="tcp:0")
    argv = list(sys.argv[1:] if argv is None else argv)
    # getopt takes "--home -35.3,149.1,584,0"; argparse would read the value as an option
    for i, a in enumerate(argv[:-1]):
        if a == "--home":
            argv[i : i + 2] = [f"--home={argv[i + 1]}"]
            break
    args = ap.parse_args(argv)
    if not args.model.startswith("JSON:"):
        print(f"stand-in: only --model JSON:HOST; got {args.model}", file=sys.stderr)
        return 2
    params: dict[str, float] = {}
    for path in filter(None, args.defaults.split(",")):
        params.update(read_params(Path(path)))
    rate = int(params.get("SIM_RATE_HZ", 1200))
    json_port, tcp_port = 9002 + 10 * args.instance, 5760 + 10 * args.instance
    physics = JsonPhysicsClient(args.model.split(":", 1)[1], json_port, rate)
    vehicle = SimVehicle(physics_hz=rate, control_hz=200.0, dynamics=physics)
    autopilot = SimAutopilot(vehicle, ready_after_s=2.0)
    server = MavlinkServer(autopilot, [f"tcpin:127.0.0.1:{tcp_port}"])
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(
        f"stand-in ArduCopter: JSON physics to udp {json_port} at {rate} Hz, MAVLink on tcp"
        f" {tcp_port}, speedup {args.speedup:g}",
        flush=True,
    )
    wall0, sim0 = time.monotonic(), vehicle.time_s
    try:
        while not stop.is_set():
            if server.poll():
                autopilot.update_target()
            vehicle.advance(vehicle.time_s + AUTOPILOT_PERIOD_S)
            autopilot.tick()
            server.flush()
            ahead = (vehicle.time_s - sim0) / args.speedup - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)
    finally:
        server.close()
        physics.close()
    print(f"stand-in ArduCopter: stopped after {physics.frame_count} frames", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
