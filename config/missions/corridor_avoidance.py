"""Example mission: take off, fly obstacle avoidance for a while, land.

Against the SITL (in another terminal: ``beesight sitl --world straight_corridor``):

    python3 corridor_avoidance.py --seconds 20

On a real vehicle give the flight controller's link and the camera, e.g.
``--connect /dev/ttyAMA0,921600 --camera /dev/video0``.
"""

import argparse

from beesight.companion.mission import Mission


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="udpout:127.0.0.1:14550")
    p.add_argument("--camera", default="http://127.0.0.1:8080/stream.mjpg")
    p.add_argument("--height", type=float, default=1.5, help="take-off height, m")
    p.add_argument("--seconds", type=float, default=20.0, help="avoidance time, s")
    p.add_argument("--config", help="TOML overriding config/default.toml")
    p.add_argument("--log-dir")
    args = p.parse_args()
    with Mission(
        args.connect,
        camera=args.camera,
        config=args.config,
        log_dir=args.log_dir and __import__("pathlib").Path(args.log_dir),
    ) as m:
        m.wait_ready()
        m.set_mode("OFFBOARD" if m.is_px4 else "GUIDED")
        m.arm()
        m.takeoff(args.height)
        reason = m.avoid(seconds=args.seconds)
        print(f"avoidance ended: {reason.value}")
        if m.guard.ours():  # never after a takeover or a signal (the stop path ran instead)
            m.land()
            print("landed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
