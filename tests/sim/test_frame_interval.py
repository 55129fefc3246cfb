"""The frame interval the runner and the env share: the env's oracle flight stack flies ``uavtrack run``'s chase."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.flight_stack import FlightStack, Measurement
from scenes.loader import load_scene
from sim.envs import ActiveTrackingEnv, FlightStackPolicy
from sim.loop.frame_interval import FlightTimes
from sim.loop.latency import LatencyQueue
from sim.loop.oracle import Oracle
from sim.loop.runner import ClosedLoop, RunOptions

# chase_car, seed 1, 300 frames (10 s at 30 Hz), stripped to what builds fast; both sides get the same scene
SCENE = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256, "environment.trees": 0,
         "environment.distractor_cars": 0, "environment.pedestrians": 0, "duration_s": 10.0}
SEED, FRAMES = 1, 300


class _Positions:
    """A run observer that keeps each frame's exact vehicle position (frames.csv rounds it)."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []

    def on_frame(self, row, image, result) -> None:
        self.rows.append(np.array(row.uav_pos, float))

    def on_event(self, event) -> None:
        pass

    def close(self, error) -> None:
        pass


@pytest.fixture(scope="module")
def run_positions() -> np.ndarray:
    """``uavtrack run chase_car --seed 1 --tracker oracle``'s vehicle position per frame, (300, 3) m."""
    seen = _Positions()
    rec = ClosedLoop(load_scene("chase_car", {**SCENE, "seed": SEED}), RunOptions(tracker="oracle"),
                     observer=seen).run()
    assert rec.error is None and len(seen.rows) == FRAMES
    return np.array(seen.rows)


@pytest.mark.rendering
def test_the_envs_frame_interval_flown_by_the_runners_control_is_the_runs_trajectory(run_positions):
    # The env's own world and FrameInterval, each control step commanded as the runner commands it: the flight
    # stack, handed the oracle's result of frame k at control step k * cpf + latency_control_steps. Same world,
    # same interval, same commands: the same physics to the last bit.
    env = ActiveTrackingEnv("chase_car", SCENE, tracker="oracle")
    env.reset(seed=SEED)
    cfg, interval = env.cfg, env.interval
    stack = FlightStack(cfg.flight, env.platform, env.airspace, cfg.target.kind,
                        confidence_is_evidence=Oracle.confidence_is_evidence)
    oracle, queue = Oracle(), LatencyQueue()

    def control(step, state):
        for m in queue.due(step):
            stack.observe(m)
        cmd = stack.step(state, interval.dt_ctrl)
        return cmd.motor_thrusts, cmd.gimbal_rates

    positions = []
    for k in range(FRAMES):
        e = interval.expose(k)
        positions.append(e.state.position.copy())
        oracle.submit(k, e.images[0], e.truth.box if k == 0 else None, truth_box=e.truth.box)
        res, _ = oracle.collect()
        step = k * interval.ctrl_per_frame + cfg.latency_control_steps
        queue.push(step, Measurement(frame_time=e.t, available_time=step * interval.dt_ctrl,
                                     box=np.asarray(res.box, float), score=float(res.score),
                                     confidence=float(res.confidence), cam_pos=e.state.cam_pos,
                                     cam_rot=e.state.cam_rot))
        interval.fly(k, control, FlightTimes())
    env.close()
    np.testing.assert_array_equal(np.array(positions), run_positions)


@pytest.mark.rendering
def test_the_envs_oracle_flight_stack_policy_flies_the_runs_chase(run_positions):
    # Agreed: scene, seed, world, frame interval, the oracle's measurement (truth box, score, confidence), its
    # latency (1 frame: env.track_delay_frames == latency_control_steps / cpf) and the exact vehicle state.
    # Not agreed, by the env's design: the policy steps the stack once per frame (dt = 1/30 s, at the exposure's
    # state) and flies what it asks for through the action space (clipped, held over the frame) and the
    # VelocityCommand carrot cascade; the run steps it at each of the 4 control steps and flies its set-points
    # through its own position loop. So the trajectories part while the car pulls away (0-5 m/s in 4 s; measured
    # 0.91 m apart at most, at frame 100, as the car reaches its cruise) and close in again at the steady cruise
    # (measured 0.084 m at most over the last 50 frames).
    env = ActiveTrackingEnv("chase_car", SCENE, tracker="oracle", max_steps=FRAMES - 1)
    assert env.track_delay_frames * (env.cfg.rates.control_hz // env.cfg.rates.camera_hz) \
        == env.cfg.latency_control_steps
    obs, info = env.reset(seed=SEED)
    policy = FlightStackPolicy(env)
    policy.reset(obs, info)
    positions, done = [info["vehicle_state"]["position"].copy()], False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        positions.append(info["vehicle_state"]["position"].copy())
        done = term or trunc
    env.close()
    assert not term and len(positions) == FRAMES
    apart = np.linalg.norm(np.array(positions) - run_positions, axis=1)
    assert apart[0] == 0.0  # the same start
    assert apart.max() < 1.0, apart.max()  # under 7 % of the 14 m standoff while the car accelerates
    assert apart[-50:].max() < 0.1, apart[-50:].max()  # the same steady chase
