"""Example mission: obstacle avoidance for 20 s down a corridor (the script's end lands).

In the lockstep SITL:  beesight sim --mission corridor_avoidance
On a vehicle:          python3 corridor_avoidance.py --connect /dev/ttyAMA0,921600 \
                           --camera /dev/video0
"""

from beesight.companion.mission.script import fly_script

WORLD = "straight_corridor"
SECONDS = 20.0


def run(m):
    return m.avoid(seconds=SECONDS)


if __name__ == "__main__":
    raise SystemExit(fly_script(run, __doc__.splitlines()[0]))
