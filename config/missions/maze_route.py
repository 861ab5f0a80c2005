"""Example mission: through the maze to its exit along the way that has no dead end (north,
east, north, east through the 3 m cells), turning at each corner.

In the lockstep SITL:  beesight sim --mission maze_route
On a vehicle:          python3 maze_route.py --connect ... --camera ...
"""

from beesight.companion.mission.script import fly_script

WORLD = "maze"
ROUTE = [(6.0, 0.0), (6.0, 6.0), (12.0, 6.0), (12.0, 12.0)]  # cell centres at the turns


def run(m):
    return m.fly_route(ROUTE, timeout_s=60.0)


if __name__ == "__main__":
    raise SystemExit(fly_script(run, __doc__.splitlines()[0]))
