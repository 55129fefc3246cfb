"""One camera frame's interval of the closed loop: fly it, then expose the next frame.

``uavtrack run`` (:class:`sim.loop.runner.ClosedLoop`) and the Gymnasium env
(:class:`sim.envs.ActiveTrackingEnv`) step the world through this one class;
they differ only in what computes each control step's command (the flight
stack fed by the latency queue; the env's velocity command) and in what they
do with an exposure.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from controllers.flight_stack import VehicleState

from ..sensors.capture import Capture
from ..sensors.truth import GroundTruth
from ..world import SimulationDiverged, VehicleStruck, World
from ..world.strike import StrikeCheck
from .jitter import JitterMeter

# one control step's command: (control step index, vehicle state at its start) -> (motor thrusts (4,) N,
# gimbal pan and tilt rates (2,) rad/s)
Control = Callable[[int, VehicleState], tuple[np.ndarray, np.ndarray]]


def vehicle_state(world: World, t: float) -> VehicleState:
    """The simulator's exact vehicle state at time ``t`` (s): pose, velocity, body rates, gimbal and camera pose.

    The flight stack flies on it as its navigation solution: no estimator
    error is modelled.
    """
    position, velocity, rotation, body_rates, gimbal, cam_pos, cam_rot = world.vehicle_readout()
    return VehicleState(t=t, position=position, velocity=velocity, rotation=rotation, body_rates=body_rates,
                        gimbal=gimbal, cam_pos=cam_pos, cam_rot=cam_rot)


@dataclass
class FlightTimes:
    """Wall time spent in one frame interval's control steps and physics, s (added to step by step)."""

    control_s: float = 0.0  # reading the vehicle state, computing the command, setting the actuators
    physics_s: float = 0.0  # moving the movers, the physics steps, the jitter samples


@dataclass(frozen=True)
class Exposure:
    """What is read at one frame's exposure instant.

    Attributes
    ----------
    t : float
        Exposure time, s.
    images : tuple of ndarray
        Each capture's BGR frame (H, W, 3) uint8, in the order of the
        captures; their own buffers, overwritten by the next exposure.
    state : VehicleState
        The exact vehicle state at ``t``.
    truth : FrameTruth
    render_s, truth_s : float
        Wall time of the captures and of the truth, s.
    """

    t: float
    images: tuple[np.ndarray, ...]
    state: VehicleState
    truth: object  # FrameTruth
    render_s: float
    truth_s: float


class FrameInterval:
    """Flies the world from one camera frame to the next and exposes each frame.

    Parameters
    ----------
    world : World
    captures : sequence of Capture
        What renders each frame (the env has two: the observation and the
        tracker's full-resolution frame). When any needs the physics steps
        (motion blur), every one is called after each physics step.
    truth : GroundTruth
    jitter : JitterMeter, optional
        Gets the camera's rotation at every physics step.
    strike : StrikeCheck, optional
        Made by :meth:`StrikeCheck.of_world`: tests the vehicle's pose after
        every control step's physics (None: the solids are ghosts).
    """

    def __init__(self, world: World, captures: Sequence[Capture], truth: GroundTruth,
                 jitter: JitterMeter | None = None, strike: StrikeCheck | None = None) -> None:
        rates = world.cfg.rates
        self.world, self.captures, self.truth, self.jitter = world, tuple(captures), truth, jitter
        self.strike = strike
        self.camera_hz = rates.camera_hz
        self.ctrl_per_frame = rates.control_hz // rates.camera_hz
        self.phys_per_ctrl = rates.physics_hz // rates.control_hz
        self.dt_ctrl = 1.0 / rates.control_hz
        needs = any(c.needs_physics_steps for c in self.captures)
        self._hook = self._on_physics_step if needs else None
        self._camera_rots = np.empty((self.phys_per_ctrl, 3, 3)) if jitter is not None else None  # one control step's

    def _on_physics_step(self, t: float) -> None:
        for capture in self.captures:
            capture.on_physics_step(t)

    def fly(self, k: int, control: Control, times: FlightTimes) -> None:
        """The control steps and physics from frame ``k``'s exposure to frame ``k + 1``'s.

        ``control`` gives each control step's command from the vehicle state
        at its start; ``times`` is added to after every control step, so what
        ran before a divergence is counted.

        The target and the distractors move only at the control step that
        ends the interval (unless sub-exposures render in between): their
        geoms are all visual (``contype = 0``), so their poses never enter
        the dynamics, and they are read only by the next exposure's render
        and truth, which see the same poses as when they moved every step.

        The strike check, when there is one, tests the pose after each
        control step's physics at that step's end time, the movers where
        their paths put them then (:meth:`StrikeCheck.check_flight`); its
        time counts as physics.

        Raises
        ------
        SimulationDiverged
            After the physics steps of the control step that diverged (their
            camera samples still reach the jitter meter).
        VehicleStruck
            After the physics steps of the control step that ended in a solid
            (a :class:`SimulationDiverged` too; its camera samples reach the
            meter).
        """
        w, dt, hook, cams, strike = self.world, self.dt_ctrl, self._hook, self._camera_rots, self.strike
        last = self.ctrl_per_frame - 1
        for c in range(self.ctrl_per_frame):
            step = k * self.ctrl_per_frame + c
            tc = time.perf_counter()
            thrusts, gimbal_rates = control(step, vehicle_state(w, step * dt))
            w.set_motor_thrusts(thrusts)
            w.set_gimbal_rates(gimbal_rates[0], gimbal_rates[1])
            tp = time.perf_counter()
            times.control_s += tp - tc
            if c == last or hook is not None:
                w.update_kinematics((step + 1) * dt)
            try:
                w.step(self.phys_per_ctrl, on_step=hook, camera_out=cams)
            except SimulationDiverged:
                if cams is not None:
                    self.jitter.add_block(cams)
                raise
            if cams is not None:
                self.jitter.add_block(cams)
            if strike is not None:
                hit = strike.check_flight(w, (step + 1) * dt)
                if hit is not None:
                    times.physics_s += time.perf_counter() - tp
                    raise VehicleStruck(hit)
            times.physics_s += time.perf_counter() - tp

    def expose(self, k: int) -> Exposure:
        """Capture frame ``k`` with every capture and read the vehicle state and the truth at its instant."""
        w = self.world
        t = k / self.camera_hz
        w.sync_kinematics()
        t0 = time.perf_counter()
        images = tuple(capture.capture(k) for capture in self.captures)
        t1 = time.perf_counter()
        state = vehicle_state(w, t)
        truth = self.truth.measure(w.data, state.cam_pos, state.cam_rot, w.target_state(t))
        t2 = time.perf_counter()
        return Exposure(t=t, images=images, state=state, truth=truth, render_s=t1 - t0, truth_s=t2 - t1)
