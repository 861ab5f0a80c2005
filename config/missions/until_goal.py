"""Example mission: avoid obstacles until the vehicle has flown a given distance north of
where it took off (a condition on the vehicle's own position), then hold and land.

    beesight sitl --world pillars &
    python3 until_goal.py --distance 25
"""

import argparse
from pathlib import Path

from beesight.companion.mission import Mission


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="udpout:127.0.0.1:14550")
    p.add_argument("--camera", default="http://127.0.0.1:8080/stream.mjpg")
    p.add_argument("--distance", type=float, default=25.0, help="metres north to fly")
    p.add_argument("--timeout", type=float, default=90.0, help="give up after, s")
    p.add_argument("--log-dir")
    args = p.parse_args()
    with Mission(
        args.connect, camera=args.camera, log_dir=Path(args.log_dir) if args.log_dir else None
    ) as m:
        m.wait_ready()
        m.set_mode("OFFBOARD" if m.is_px4 else "GUIDED")
        m.arm()
        m.takeoff(1.5)
        start_north = m.link.state.position_ned_m[0]
        reason = m.avoid(
            seconds=args.timeout,
            until=lambda: m.link.state.position_ned_m[0] - start_north >= args.distance,
        )
        print(f"avoidance ended: {reason.value}")
        if m.guard.ours():  # never after a takeover or a signal (the stop path ran instead)
            m.land()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
