"""The gimbal camera as one sensor: render, motion blur over the exposure, then image degradations."""

from __future__ import annotations

import cv2
import numpy as np

from scenes.config import SceneConfig

from ..seeds import stream
from .camera import CameraRenderer, Intrinsics
from .degradation import ImageDegrader, blur_kernel_from_rate, small_rotation


class Capture:
    """Produces each frame the tracker sees, as uint8 BGR (H, W, 3), into one preallocated buffer.

    ``motion_blur = "subframes"`` averages renders at ``blur_subframes`` instants
    spread over the exposure that ends at the frame; ``"kernel"`` smears the
    frame with a line kernel from the camera's angular rate over the last
    physics step. Both need :meth:`on_physics_step` called after every physics
    step (``World.step(..., on_step=capture.on_physics_step)``).

    Parameters
    ----------
    world : sim.world.World
    cfg : SceneConfig
    K : Intrinsics
    """

    def __init__(self, world, cfg: SceneConfig, K: Intrinsics) -> None:
        self.world = world
        self.K = K
        self.dist = cfg.disturbances
        self.frame_dt = 1.0 / cfg.rates.camera_hz
        self.renderer = CameraRenderer.for_world(world, K.width, K.height)
        self.bgr = np.empty((K.height, K.width, 3), np.uint8)
        self.degrader = ImageDegrader(self.dist, stream(cfg.seed, "sensor_noise"), self.bgr.shape)
        self._subframes = self.dist.motion_blur == "subframes"
        self._kernel = self.dist.motion_blur == "kernel"
        self._acc = np.zeros(self.bgr.shape, np.float32) if self._subframes else None
        self._acc_n = 0
        self._blur_times: list[float] = []
        self._rot_prev: np.ndarray | None = None
        self._rot_last: np.ndarray | None = None

    @property
    def needs_physics_steps(self) -> bool:
        """Whether :meth:`on_physics_step` must be called after every physics step."""
        return self._subframes or self._kernel

    def capture(self, k: int) -> np.ndarray:
        """Frame ``k`` at the current state; returns the internal buffer (overwritten by the next call)."""
        rgb = self.renderer.render(self.world.data)
        if self._subframes and self._acc_n:
            self._acc += rgb
            frame = self._acc / np.float32(self._acc_n + 1)
            cv2.cvtColor(np.rint(frame).astype(np.uint8), cv2.COLOR_RGB2BGR, dst=self.bgr)
        else:
            cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR, dst=self.bgr)
        if self._subframes:
            self._acc[:] = 0
            self._acc_n = 0
            n = self.dist.blur_subframes
            t_next = (k + 1) * self.frame_dt
            # the next frame's other n-1 sub-exposures, evenly spread over the exposure that ends at it
            self._blur_times = [t_next - self.dist.exposure_ms / 1000.0 * (n - 1 - i) / max(n - 1, 1)
                                for i in range(n - 1)]
        if self._kernel and self._rot_prev is not None:
            omega = small_rotation(self._rot_prev.T @ self._rot_last) / self.world.dt
            kernel = blur_kernel_from_rate(omega, self.dist.exposure_ms / 1000.0, self.K.fx)
            if kernel is not None:
                cv2.filter2D(self.bgr, -1, kernel, dst=self.bgr)
        if self.degrader.active:
            self.degrader.apply(self.bgr)
        return self.bgr

    def on_physics_step(self, t: float) -> None:
        """Keep the camera rotation (kernel blur) and render a sub-exposure when one is due (subframes)."""
        w = self.world
        if self._kernel:
            self._rot_prev = self._rot_last
            self._rot_last = w.data.cam_xmat[w.camera_id].reshape(3, 3).copy()
        if self._blur_times and t >= self._blur_times[0] - 1e-9:
            self._blur_times.pop(0)
            w.sync_kinematics()
            self._acc += self.renderer.render(w.data)
            self._acc_n += 1

    def close(self) -> None:
        self.renderer.close()
