"""Helpers for flying the simulated autopilot in-process (no sockets)."""

import math

from beesight.companion.mavlink.dialect import mavlink
from beesight.sitl.autopilot.ardupilot import SimAutopilot
from beesight.sitl.vehicle.simulated import SimVehicle

VEL_YAWRATE = 0x05C7
VEL_ONLY = 0x0DC7
POS_ONLY = 0x0DF8


class InProcessSitl:
    def __init__(self, yaw_deg: float = 0.0, ready_after_s: float = 2.0):
        self.vehicle = SimVehicle((0.0, 0.0, 0.0), math.radians(yaw_deg))
        self.ap = SimAutopilot(self.vehicle, ready_after_s=ready_after_s)
        self.gcs = mavlink.MAVLink(None, 255, 190)  # the test's ground station

    @property
    def state(self):
        return self.vehicle.state

    def run(self, seconds: float, every=None):
        """Advance at the autopilot's 100 Hz; ``every(self)`` is called each tick."""
        for _ in range(int(round(seconds / 0.01))):
            if every is not None:
                every(self)
            self.vehicle.advance(self.vehicle.time_s + 0.01)
            self.ap.tick()

    def send(self, msg):
        self.ap.handle(msg)
        acks = [m for m in self.ap.outbox if m.get_type() == "COMMAND_ACK"]
        self.ap.outbox.clear()
        return acks[-1].result if acks else None

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(self.gcs.command_long_encode(1, 1, cmd, 0, *p))

    def set_mode(self, name):
        from beesight.sitl.autopilot.ardupilot import COPTER_MODES

        return self.command(
            mavlink.MAV_CMD_DO_SET_MODE,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            COPTER_MODES[name],
        )

    def takeoff_to(self, alt_m: float):
        self.run(max(0.0, self.ap.ready_after_s - self.vehicle.time_s) + 0.1)
        assert self.set_mode("GUIDED") == mavlink.MAV_RESULT_ACCEPTED
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == 0
        for _ in range(1000):
            self.run(0.1)
            if self.ap.takeoff_alt_m is None:
                break
        assert self.ap.flying and self.ap.takeoff_alt_m is None
        self.run(2.0)

    def velocity(
        self,
        forward,
        right,
        down=0.0,
        frame=mavlink.MAV_FRAME_BODY_OFFSET_NED,
        mask=VEL_YAWRATE,
        yaw_rate=0.0,
    ):
        return self.ap.handle(
            self.gcs.set_position_target_local_ned_encode(
                int(self.vehicle.time_s * 1000),
                1,
                1,
                frame,
                mask,
                0,
                0,
                0,
                forward,
                right,
                down,
                0,
                0,
                0,
                0,
                yaw_rate,
            )
        )

    def stream(self, forward, right, seconds, **kw):
        """Send the setpoint at 10 Hz for ``seconds``."""
        ticks = {"n": 0}

        def send(sim):
            if ticks["n"] % 10 == 0:
                sim.velocity(forward, right, **kw)
            ticks["n"] += 1

        self.run(seconds, every=send)


def hovering(cfg, world_name: str = "straight_corridor"):
    """A lockstep rig with the companion's mission taken off to 1.5 m in GUIDED: (rig,
    mission). Close both when done (``mission.close()``, ``rig.runner.close()``)."""
    from beesight.companion.mission import Mission
    from beesight.sitl.flights.lockstep import build_rig
    from beesight.sitl.world.files import load_world

    rig = build_rig(cfg, load_world(world_name))
    mission = Mission(rig.link, rig.camera, cfg, print_status=False, write_logs=False)
    mission.wait_ready()
    mission.set_mode("GUIDED")
    mission.arm()
    mission.takeoff(1.5)
    return rig, mission
