"""Example mission: fly down the straight corridor to its far end, turn round (180 degrees,
hovering), and come back to where it took off.

In the lockstep SITL:  beesight sim --mission corridor_there_and_back
On a vehicle:          python3 corridor_there_and_back.py --connect ... --camera ...
"""

from beesight.companion.mission.script import fly_script

WORLD = "straight_corridor"


def run(m):
    out = m.fly_to((24.0, 0.0), timeout_s=60.0)
    if not out.ok:
        return [out]
    turned = m.turn_by(180.0)
    if not turned.ok:
        return [out, turned]
    return [out, turned, m.return_home(timeout_s=60.0)]


if __name__ == "__main__":
    raise SystemExit(fly_script(run, __doc__.splitlines()[0]))
