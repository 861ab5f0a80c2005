"""Example mission: a route that weaves through the pillar field, the avoidance sidestepping
the pillars between the waypoints and pulling back to each leg's line when the way is clear.

In the lockstep SITL:  beesight sim --mission pillars_route
On a vehicle:          python3 pillars_route.py --connect ... --camera ...
"""

from beesight.companion.mission.script import fly_script

WORLD = "pillars"
ROUTE = [(10.0, 3.0), (20.0, -3.0), (32.0, 0.0)]


def run(m):
    return m.fly_route(ROUTE, timeout_s=60.0)


if __name__ == "__main__":
    raise SystemExit(fly_script(run, __doc__.splitlines()[0]))
