"""The mission ``beesight bench safety`` flies for its turn and route phases, run as a board
runs a mission script (``python3 safety_mission.py --connect ... --camera ...``): a turn,
back, then a leg down the corridor."""

WORLD = "straight_corridor"


def run(m):
    m.turn_to(25)
    m.turn_to(0)
    return m.fly_to((12.0, 0.0), timeout_s=40.0)


if __name__ == "__main__":
    from beesight.companion.mission.script import fly_script

    raise SystemExit(fly_script(run, __doc__))
