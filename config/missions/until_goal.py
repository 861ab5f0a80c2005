"""Example mission: avoid obstacles until the vehicle has flown 25 m north of where it took
off (a condition on the vehicle's own position), then hold (the script's end lands).

In the lockstep SITL:  beesight sim --mission until_goal
On a vehicle:          python3 until_goal.py --connect ... --camera ...
"""

from beesight.companion.mission.script import fly_script

WORLD = "pillars"
DISTANCE_M = 25.0
TIMEOUT_S = 90.0


def run(m):
    start_north = m.state.position_ned_m[0]
    return m.avoid(
        seconds=TIMEOUT_S,
        until=lambda: m.state.position_ned_m[0] - start_north >= DISTANCE_M,
    )


if __name__ == "__main__":
    raise SystemExit(fly_script(run, __doc__.splitlines()[0]))
