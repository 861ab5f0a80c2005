"""Example mission: the corner world taken by a turn: up the corridor to the corner, a
quarter turn to the right (hovering), and along the second corridor to its end.

In the lockstep SITL:  beesight sim --mission corner_turn
On a vehicle:          python3 corner_turn.py --connect ... --camera ...
"""

from beesight.companion.mission.script import fly_script

WORLD = "corner"


def run(m):
    return m.fly_route([(15.5, 0.0), (15.5, 13.0)], timeout_s=60.0)


if __name__ == "__main__":
    raise SystemExit(fly_script(run, __doc__.splitlines()[0]))
