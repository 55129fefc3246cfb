"""Rendering a scene's frames (``uavtrack render``): with the truth drawn, clean, or as one contact sheet."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from scenes.config import SceneConfig

from ..sensors.camera import CameraRenderer, check_gl, intrinsics_of
from ..sensors.truth import FrameTruth, GroundTruth
from ..world import World, place_behind_target

TRUTH_COLOR = (0, 255, 0)  # BGR
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def draw_box(img_bgr: np.ndarray, box, color, label: str | None = None) -> None:
    """Draw an (x, y, w, h) 1-based box in place."""
    if box is None or not np.all(np.isfinite(box)):
        return
    x, y, w, h = box
    p0 = (int(round(x - 1)), int(round(y - 1)))
    p1 = (int(round(x - 1 + w)), int(round(y - 1 + h)))
    cv2.rectangle(img_bgr, p0, p1, color, 1, cv2.LINE_AA)
    if label:
        cv2.putText(img_bgr, label, (p0[0], max(p0[1] - 4, 10)), _FONT, 0.4, color, 1, cv2.LINE_AA)


def _outlined_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float) -> None:
    """White text with a dark outline, readable on any background."""
    for dx, dy in ((-1, -1), (-1, 1), (1, -1), (1, 1)):  # a thicker stroke would advance wider than the text
        cv2.putText(img, text, (org[0] + dx, org[1] + dy), _FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, scale, (255, 255, 255), 1, cv2.LINE_AA)


def render_frames(cfg: SceneConfig, times) -> Iterator[tuple[float, np.ndarray, FrameTruth]]:
    """Render the scene at ``times`` (s) from the standoff pose.

    The vehicle is placed kinematically behind the target at each time (no
    controller), so this shows exactly what the camera and truth give.

    Yields
    ------
    t : float
    bgr : ndarray, shape (H, W, 3), uint8
        A fresh array per frame.
    truth : FrameTruth
    """
    world = World(cfg)
    K = intrinsics_of(cfg)
    check_gl(world.model, K.width, K.height)
    cam = CameraRenderer.for_world(world, K.width, K.height)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, K,
                        visibility=cfg.truth.visibility)
    try:
        for t in times:
            place_behind_target(world, float(t))
            rgb = cam.render(world.data)
            pos, rot = world.camera_pose()
            ft = truth.measure(world.data, pos, rot, world.target_state(float(t)))
            yield float(t), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), ft
    finally:
        cam.close()
        truth.close()


def render_sequence(cfg: SceneConfig, frames: int, out_dir: Path, progress=None, clean: bool = False) -> list[dict]:
    """Write the first ``frames`` camera frames as PNGs, with the truth box drawn unless ``clean``.

    Returns
    -------
    list of dict
        Per-frame truth (time, box, visible fraction, in-frame flag).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    dt = 1.0 / cfg.rates.camera_hz
    rows = []
    for k, (t, bgr, ft) in enumerate(render_frames(cfg, dt * np.arange(frames))):
        if not clean:
            draw_box(bgr, ft.box, TRUTH_COLOR, f"truth vis {ft.visible_fraction:.2f}")
        cv2.imwrite(str(out_dir / f"{k + 1:06d}.png"), bgr)
        rows.append({"t": t, "box": ft.box.tolist(), "visible_fraction": ft.visible_fraction, "in_frame": ft.in_frame})
        if progress:
            progress(1)
    return rows


def contact_sheet_times(duration_s: float, n: int) -> np.ndarray:
    """``n`` instants spread evenly over the run, each in the middle of its share, s."""
    return (np.arange(n) + 0.5) * duration_s / n


def contact_sheet(cfg: SceneConfig, n: int, path: Path, columns: int = 4, tile_width: int = 320,
                  progress=None) -> list[dict]:
    """One PNG of ``n`` clean frames spread across the run, each stamped with its time.

    Parameters
    ----------
    cfg : SceneConfig
    n : int
        Frames on the sheet.
    path : Path
        Output PNG.
    columns : int
        Tiles per row.
    tile_width : int
        Width of each tile, px (height keeps the camera's aspect ratio).

    Returns
    -------
    list of dict
        Per-tile truth (time, box, visible fraction, in-frame flag).
    """
    if n < 1:
        raise ValueError(f"a contact sheet needs at least one frame, got {n}")
    columns = min(columns, n)
    rows_n = -(-n // columns)
    tile_h = int(round(tile_width * cfg.camera.height / cfg.camera.width))
    header = 26
    sheet = np.full((header + rows_n * tile_h, columns * tile_width, 3), 24, np.uint8)
    _outlined_text(sheet, f"{cfg.name}  (seed {cfg.seed}, {cfg.camera.width}x{cfg.camera.height}, "
                          f"kinematic standoff pose)", (6, 18), 0.5)
    rows = []
    for k, (t, bgr, ft) in enumerate(render_frames(cfg, contact_sheet_times(cfg.duration_s, n))):
        tile = cv2.resize(bgr, (tile_width, tile_h), interpolation=cv2.INTER_AREA)
        _outlined_text(tile, f"t = {t:5.1f} s", (6, tile_h - 8), 0.45)
        r, c = divmod(k, columns)
        sheet[header + r * tile_h: header + (r + 1) * tile_h, c * tile_width:(c + 1) * tile_width] = tile
        rows.append({"t": t, "box": ft.box.tolist(), "visible_fraction": ft.visible_fraction, "in_frame": ft.in_frame})
        if progress:
            progress(1)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), sheet):
        raise OSError(f"{path}: could not write the contact sheet")
    return rows
