#!/usr/bin/env python3
"""A stand-in PX4 SITL, written for the tests: started like the real one's ``bin/px4``
(``-i N``, the ``PX4_SYS_AUTOSTART`` environment), it speaks the real wire protocols a PX4
SITL does: PX4's simulator_mavlink as SimulatorMavlink.cpp does (TCP client to 4560 + N,
HEARTBEAT, HIL_STATE_QUATERNION asked for, a HIL_ACTUATOR_CONTROLS for every HIL_SENSOR: no
answer, no time) and MAVLink 2 to the offboard link (UDP to 14540 + N, as PX4 SITL sends).
The autopilot inside is the harness's own simulated PX4 personality; its physics are the
harness's, across the HIL wire, where a real PX4 SITL has them."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from beesight.sitl.autopilot.mavlink_server import MavlinkServer
from beesight.sitl.autopilot.px4 import SimPx4Autopilot
from beesight.sitl.firmware.hil_client import HilLinkError, HilPhysicsClient
from beesight.sitl.vehicle.simulated import SimVehicle

AUTOPILOT_PERIOD_S = 0.01


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="standin_px4")
    ap.add_argument("-i", "--instance", type=int, default=0)
    ap.add_argument("-d", action="store_true", help="(daemon: ignored)")
    ap.add_argument("-w", default=".", help="working folder (ignored)")
    ap.add_argument("-s", default="", help="startup script (ignored)")
    ap.add_argument("rootfs", nargs="?", default="")
    args = ap.parse_args(argv)
    print(
        f"INFO  [simulator_mavlink] Waiting for simulator to accept connection on TCP port"
        f" {4560 + args.instance}",
        flush=True,
    )
    holder: dict = {}
    physics = HilPhysicsClient("127.0.0.1", 4560 + args.instance, armed=lambda: holder["ap"].armed)
    print(f"INFO  [simulator_mavlink] Simulator connected on TCP port {4560 + args.instance}.")
    vehicle = SimVehicle(physics_hz=250.0, control_hz=250.0, dynamics=physics)
    autopilot = SimPx4Autopilot(vehicle, ready_after_s=2.0)
    physics.armed = lambda: autopilot.armed  # the controls' armed flag
    server = MavlinkServer(autopilot, [f"udpout:127.0.0.1:{14540 + args.instance}"])
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        while not stop.is_set():
            if server.poll():
                autopilot.update_target()
            vehicle.advance(vehicle.time_s + AUTOPILOT_PERIOD_S)  # the simulator paces it
            autopilot.tick()
            server.flush()
    except HilLinkError as exc:
        print(f"stand-in PX4: {exc}", flush=True)
    finally:
        server.close()
        physics.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
