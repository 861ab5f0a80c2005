"""The flight controller inside the simulation: cascaded position -> velocity -> attitude ->
rate -> motor-mix loops with limits, as a multicopter autopilot runs them.

Targets are NED velocity (with a yaw mode) or a NED position to hold. Scalar maths in plain
Python: it runs at the control rate inside the physics loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from beesight.sitl.vehicle.dynamics import GRAVITY_M_S2, MOTOR_LAYOUT, QuadParams, RigidBodyState
from beesight.vision.frames import wrap_pi

YawMode = Literal["hold", "rate", "travel"]


@dataclass(frozen=True)
class FlightTarget:
    """What the vehicle should do. ``kind``: "velocity" (``velocity_ned_m_s``), "position"
    (hold ``position_ned_m``) or "idle" (motors at rest). Yaw: "hold" ``yaw_rad``, "rate"
    ``yaw_rate_rad_s``, or "travel" (face the horizontal direction of travel)."""

    kind: Literal["velocity", "position", "idle"]
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_mode: YawMode = "hold"
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True)
class ControllerGains:
    pos_p: float = 1.0
    vel_p: float = 2.6
    vel_i: float = 0.3
    vz_p: float = 5.0
    vz_i: float = 2.0
    att_p: float = 7.0
    yaw_p: float = 3.0
    rate_p: float = 22.0
    rate_d: float = 0.25
    rate_i: float = 4.0
    max_tilt_rad: float = math.radians(30.0)
    max_speed_m_s: float = 5.0
    max_climb_m_s: float = 2.5
    max_descent_m_s: float = 1.5
    max_accel_m_s2: float = 5.0
    max_yaw_rate_rad_s: float = math.radians(90.0)


def _clamp(x: float, lim: float) -> float:
    return -lim if x < -lim else lim if x > lim else x


class FlightController:
    """Stateful (integrators); call ``update`` at a fixed ``dt_s``."""

    def __init__(
        self,
        params: QuadParams,
        gains: ControllerGains = ControllerGains(),
        inertia_kg_m2: tuple[float, float, float] = (0.010, 0.010, 0.018),
    ) -> None:
        self.p = params
        self.g = gains
        self.j = inertia_kg_m2
        # the X-frame mix as per-motor coefficients of roll, pitch and yaw torque
        a2 = 4.0 * MOTOR_LAYOUT[0][0] ** 2  # the motors sit at +-arm on both body axes
        self._mix_xy = [(-y / a2, x / a2) for x, y, _ in MOTOR_LAYOUT]
        self._mix_yaw = [spin / (4.0 * params.yaw_torque_per_thrust_m) for *_, spin in MOTOR_LAYOUT]
        self.reset()

    def reset(self) -> None:
        self._vi = [0.0, 0.0, 0.0]
        self._ri = [0.0, 0.0, 0.0]
        self._prev_rates = (0.0, 0.0, 0.0)

    def update(
        self, s: RigidBodyState, target: FlightTarget, dt_s: float
    ) -> tuple[float, float, float, float]:
        """Motor commands in [0, 1] (fraction of maximum thrust), ArduCopter motor order."""
        g = self.g
        if target.kind == "idle":
            self.reset()
            return (0.0, 0.0, 0.0, 0.0)
        vn, ve, vd = s.velocity_ned_m_s
        if target.kind == "position":
            pn, pe, pd = s.position_ned_m
            tn, te, td = target.position_ned_m
            cn, ce = g.pos_p * (tn - pn), g.pos_p * (te - pe)
            cd = g.pos_p * 1.5 * (td - pd)
        else:
            cn, ce, cd = target.velocity_ned_m_s
        sp = math.hypot(cn, ce)
        if sp > g.max_speed_m_s:
            cn, ce = cn * g.max_speed_m_s / sp, ce * g.max_speed_m_s / sp
        cd = max(-g.max_climb_m_s, min(g.max_descent_m_s, cd))

        # velocity -> acceleration (PI), NED
        en, ee, ed = cn - vn, ce - ve, cd - vd
        vi = self._vi
        vi[0] = _clamp(vi[0] + en * dt_s, 2.0)
        vi[1] = _clamp(vi[1] + ee * dt_s, 2.0)
        vi[2] = _clamp(vi[2] + ed * dt_s, 4.0)
        an = g.vel_p * en + g.vel_i * vi[0]
        ae = g.vel_p * ee + g.vel_i * vi[1]
        ad = g.vz_p * ed + g.vz_i * vi[2]
        ad = _clamp(ad, 0.8 * GRAVITY_M_S2)
        ah = math.hypot(an, ae)
        max_ah = min(g.max_accel_m_s2, (GRAVITY_M_S2 - ad) * math.tan(g.max_tilt_rad))
        if ah > max_ah:
            an, ae = an * max_ah / ah, ae * max_ah / ah

        # yaw target
        yaw = s.yaw_rad
        if target.yaw_mode == "travel" and sp > 0.3:
            yaw_des = math.atan2(ce, cn)
            yaw_rate_ff = 0.0
        elif target.yaw_mode == "rate":
            yaw_des = None
            yaw_rate_ff = _clamp(target.yaw_rate_rad_s, g.max_yaw_rate_rad_s)
        else:
            yaw_des = target.yaw_rad if target.yaw_mode == "hold" else yaw
            yaw_rate_ff = 0.0

        # acceleration -> attitude (in the heading frame)
        c, sn = math.cos(yaw), math.sin(yaw)
        a_fwd = c * an + sn * ae
        a_right = -sn * an + c * ae
        lift = GRAVITY_M_S2 - ad
        pitch_des = math.atan2(-a_fwd, lift)
        roll_des = math.atan2(a_right * math.cos(pitch_des), lift)
        roll_des = _clamp(roll_des, g.max_tilt_rad)
        pitch_des = _clamp(pitch_des, g.max_tilt_rad)
        tilt_cos = max(0.5, math.cos(s.roll_rad) * math.cos(s.pitch_rad))
        thrust_total = self.p.mass_kg * lift / tilt_cos

        # attitude -> body rates
        p_des = g.att_p * (roll_des - s.roll_rad)
        q_des = g.att_p * (pitch_des - s.pitch_rad)
        if yaw_des is not None:
            r_des = _clamp(g.yaw_p * wrap_pi(yaw_des - yaw), g.max_yaw_rate_rad_s)
        else:
            r_des = yaw_rate_ff
        # rates -> torques (PID on rate error, derivative on measurement)
        p, q, r = s.rates_body_rad_s
        ri = self._ri
        errs = (p_des - p, q_des - q, r_des - r)
        pp, pq, pr = self._prev_rates
        dr = ((p - pp) / dt_s, (q - pq) / dt_s, (r - pr) / dt_s)
        self._prev_rates = (p, q, r)
        torques = []
        for k in range(3):
            ri[k] = _clamp(ri[k] + errs[k] * dt_s, 0.5)
            accel = g.rate_p * errs[k] + g.rate_i * ri[k] - g.rate_d * dr[k] * (k < 2)
            torques.append(self.j[k] * accel)
        return self.mix(thrust_total, *torques)

    def mix(
        self, thrust_n: float, tx: float, ty: float, tz: float
    ) -> tuple[float, float, float, float]:
        """Motor commands for a collective thrust and body torques (X frame); yaw gives way
        first when motors saturate."""
        quarter = thrust_n / 4.0
        base = [quarter + cx * tx + cy * ty for cx, cy in self._mix_xy]
        yaw = [k * tz for k in self._mix_yaw]
        lo, hi = min(base), max(base)
        tmax = self.p.max_thrust_per_motor_n
        headroom = min(lo, tmax - hi)
        worst = abs(yaw[0])  # every motor's yaw share has the same magnitude
        if worst > 0 and headroom < worst:
            scale = max(0.0, headroom) / worst
            yaw = [v * scale for v in yaw]
        out = []
        for b, v in zip(base, yaw, strict=True):
            c = (b + v) / tmax
            out.append(0.0 if c < 0.0 else 1.0 if c > 1.0 else c)
        return tuple(out)
