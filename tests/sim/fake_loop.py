"""A stand-in for the closed loop that feeds the rerun logger without rendering or tracking.

What :class:`sim.rerun.loop_logger.RerunLogger` reads from a ClosedLoop at
construction (a real World for the static scene, intrinsics, scene, tracker
name), and FrameRows moving along a path.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from sim.loop.frame_row import FrameRow


def fake_loop(scene):
    """What RerunLogger reads from a ClosedLoop at construction, without the renderer."""
    import mujoco

    from sim.sensors.camera import intrinsics_of
    from sim.world import World

    world = World(scene)
    mujoco.mj_forward(world.model, world.data)
    return SimpleNamespace(world=world, K=intrinsics_of(scene), cfg=scene, options=SimpleNamespace(tracker="cpcf"),
                           tracker=SimpleNamespace(), truth=SimpleNamespace(points_body=np.array([[-2.2, -0.9, 0.0],
                                                                                                  [2.2, 0.9, 1.5]])))


def fake_row(k: int, fps: int, width: int, height: int) -> FrameRow:
    """Frame ``k``'s row: the target circles the town, the vehicle follows, the boxes sit near the centre."""
    t = k / fps
    a = 0.05 * t
    target = np.array([30 * math.cos(a), 30 * math.sin(a), 0.0])
    uav = target + np.array([-8.0, 0.0, 12.0])
    box = np.array([width / 2 - 10 + 3 * math.sin(t), height / 2 - 6, 20.0, 12.0])
    nan3 = np.full(3, math.nan)
    return FrameRow(k=k, t=t, truth_box=box, visible=1.0, in_frame=True, target_pos=target,
                    target_vel=np.array([-1.5 * math.sin(a), 1.5 * math.cos(a), 0.0]), target_yaw=a + math.pi / 2,
                    tracked=True, track_box=box + 0.5, score=20.0, confidence=0.8, h_k=0.3, uav_pos=uav,
                    uav_vel=np.zeros(3), uav_rot=np.eye(3), cam_pos=uav, cam_rot=np.eye(3), gimbal=np.zeros(2),
                    gimbal_rates=np.full(2, 0.01), gimbal_errors=np.full(2, 0.002), target_est=target,
                    target_vel_est=np.zeros(3), setpoint_pos=nan3, mode="chase", lost=False, standoff_error_m=0.4,
                    brightness=90.0, render_s=0.004, truth_s=0.003, track_s=0.008, control_s=0.001)


def small_scene_cfg():
    """chase_car at 160x120 with a small texture: the fake driver's scene."""
    from scenes.loader import load_scene

    return load_scene("chase_car", {"camera.width": 160, "camera.height": 120, "environment.texture_px": 512})
