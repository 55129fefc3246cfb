"""A velocity and yaw-rate command flown through the safety envelope and the vehicle cascade.

This is how a learned policy flies the vehicle: it asks for a velocity in the
vehicle's heading frame and a yaw rate; the same safety envelope as the
flight stack's (:mod:`controllers.safety`) limits it, and the same
position/attitude cascade and mixer (:mod:`controllers.vehicle`) turn it into
rotor thrusts. Pure numpy: nothing here knows about MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .flight_stack import FlightStackParams, Platform, VehicleState
from .safety import Airspace, SafetyEnvelope
from .vehicle import AttitudeController, Mixer, PositionController

_MOVED_M = 1e-9  # a set-point the envelope moved by more than this was overridden, m (m/s for velocities)


@dataclass(frozen=True, kw_only=True)
class VelocityCommandParams:
    """How a velocity command becomes the cascade's position set-point."""

    leash_m: float = 2.0  # the position set-point runs at most this far from the vehicle, m
    yaw_lead_deg: float = 30.0  # the yaw set-point runs at most this far ahead of the heading, deg
    descent_brake_mps2: float = 1.5  # a descent is slowed to stop at the floor with this deceleration, m/s^2
    fence_brake_mps2: float = 3.0  # flight towards the geofence is slowed to stop at it with this deceleration, m/s^2


@dataclass(frozen=True)
class VelocityStep:
    """The outputs of one control step."""

    motor_thrusts: np.ndarray  # (4,) N
    setpoint_pos: np.ndarray  # (3,) position set-point after the envelope, m (world)
    setpoint_vel: np.ndarray  # (3,) velocity feed-forward after the envelope, m/s (world)
    overridden: bool  # the envelope changed what the command asked for (geofence, floor, ceiling, speed, accel)


def heading_yaw(rotation: np.ndarray) -> float:
    """Heading of a body-to-world rotation (3, 3), rad (0 along world +x, counter-clockwise)."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def heading_to_world(velocity: np.ndarray, yaw: float) -> np.ndarray:
    """A heading-frame vector (3,) (x forward, y left, z up, level) in the world frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * velocity[0] - s * velocity[1], s * velocity[0] + c * velocity[1], velocity[2]])


def world_to_heading(velocity: np.ndarray, yaw: float) -> np.ndarray:
    """A world-frame vector (3,) in the heading frame (x forward, y left, z up, level)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1], velocity[2]])


class VelocityCommand:
    """Velocity (heading frame) and yaw-rate commands in, rotor thrusts out, through the safety envelope.

    Every control step a position set-point (the "carrot") advances with the
    velocity the envelope allowed on the previous step, held within
    ``leash_m`` of the vehicle so it cannot wind up while the vehicle lags; the
    commanded velocity is its feed-forward. The envelope then clamps both as
    it clamps the flight stack's set-points. Where it moved the carrot (the
    floor, the ceiling, the geofence), the feed-forward component that pushes
    against the move is dropped: otherwise a descent command held at the floor
    would drag the vehicle through it.

    Parameters
    ----------
    flight : FlightStackParams
        The scene's ``[flight]`` table: vehicle gains and safety limits.
    platform : Platform
    airspace : Airspace
    params : VelocityCommandParams
    """

    def __init__(self, flight: FlightStackParams, platform: Platform, airspace: Airspace,
                 params: VelocityCommandParams = VelocityCommandParams()) -> None:
        self.params = params
        self.position_ctrl = PositionController(platform.mass_kg, flight.vehicle,
                                                max_thrust_n=4 * platform.max_rotor_thrust_n)
        self.attitude_ctrl = AttitudeController(platform.inertia_kgm2, flight.vehicle)
        self.mixer = Mixer(platform.rotor_xy, platform.yaw_moment, platform.max_rotor_thrust_n)
        self.envelope = SafetyEnvelope(flight.safety, airspace)
        self._yaw_lead = math.radians(params.yaw_lead_deg)
        self._carrot = np.zeros(3)
        self._vel = np.zeros(3)
        self._yaw_sp = 0.0

    def reset(self, state: VehicleState) -> None:
        """Start holding the vehicle's current position and heading."""
        self.position_ctrl.reset()
        self.attitude_ctrl.reset()
        self.envelope.reset()
        self._carrot = np.asarray(state.position, float).copy()
        self._vel = np.zeros(3)
        self._yaw_sp = heading_yaw(state.rotation)

    def _brake(self, vel: np.ndarray, position: np.ndarray) -> None:
        """Slow ``vel`` (3,) in place so the vehicle can stop at the floor under it and at the geofence.

        The envelope clamps where the set-point is, not how fast it goes
        there; a vehicle still moving at the commanded speed when its
        set-point stops would overshoot the limit by its braking distance.
        """
        p = self.params
        here = np.asarray(position[:2], float)
        room = float(position[2]) - self.envelope.min_altitude(here, here)
        vel[2] = max(vel[2], -math.sqrt(2 * p.descent_brake_mps2 * max(room, 0.0)))
        f = self.envelope.fence
        for axis in (0, 1):
            lo, hi = f[2 * axis] - position[axis], f[2 * axis + 1] - position[axis]
            vel[axis] = min(max(vel[axis], -math.sqrt(2 * p.fence_brake_mps2 * max(-lo, 0.0))),
                            math.sqrt(2 * p.fence_brake_mps2 * max(hi, 0.0)))

    def step(self, state: VehicleState, velocity: np.ndarray, yaw_rate: float, dt: float) -> VelocityStep:
        """One control step.

        Parameters
        ----------
        state : VehicleState
        velocity : ndarray, shape (3,)
            Wanted velocity in the heading frame (x forward, y left, z up), m/s.
        yaw_rate : float
            Wanted heading rate, rad/s (counter-clockwise).
        dt : float
            Control step, s.
        """
        yaw = heading_yaw(state.rotation)
        lead = math.remainder(self._yaw_sp + yaw_rate * dt - yaw, 2 * math.pi)
        self._yaw_sp = yaw + min(max(lead, -self._yaw_lead), self._yaw_lead)
        wanted_vel = heading_to_world(velocity, yaw)
        asked_vel = wanted_vel.copy()
        self._brake(wanted_vel, state.position)
        wanted_pos = self._carrot + self._vel * dt
        off = wanted_pos - state.position
        reach = float(np.linalg.norm(off))
        if reach > self.params.leash_m:
            wanted_pos = state.position + off * (self.params.leash_m / reach)
        pos, vel = self.envelope.apply(wanted_pos, wanted_vel, state.position, state.velocity, dt)
        moved = pos - wanted_pos
        against = (np.abs(moved) > _MOVED_M) & (vel * moved < 0)
        vel[against] = 0.0
        overridden = bool(np.any(np.abs(moved) > _MOVED_M) or np.any(np.abs(vel - asked_vel) > _MOVED_M))
        self._carrot, self._vel = pos, vel
        att = self.position_ctrl.update(pos, vel, self._yaw_sp, state.position, state.velocity, dt)
        torque = self.attitude_ctrl.update(att.rotation, state.rotation, state.body_rates, dt)
        # collective along the current body z, as the flight stack does
        thrust = max(att.thrust * float(state.rotation[:, 2] @ att.rotation[:, 2]), 0.0)
        return VelocityStep(motor_thrusts=self.mixer.mix(thrust, torque), setpoint_pos=pos.copy(),
                            setpoint_vel=vel.copy(), overridden=overridden)
