"""How much the simulated frames look like real UAV footage, by image statistics.

Usage: python benchmarks/realism.py [--scenes chase_car,person_walk,...|uav123] [--frames 8] [--real-frames 12]
                                    [--closed-loop] [--size-samples 60] [--save DIR]

Every scene is rendered at its own camera (oracle-flown through the closed
loop with ``--closed-loop``, otherwise the vehicle is placed kinematically
at the scene's standoff behind the target, which is much cheaper) and its
frames are compared with the shared UAV123 frames (``$UAVTRACK_UAV123`` or
``../shared/data/uav123_10fps``). All images are resized to 640 px width.
A scene group's name (``uav123``: the scenes in ``scenes/uav123/``) stands for all its scenes.

Columns (medians over frames):
- ``dx640`` mean |dI/dx| of the grey image at 640 px, 0-255 units;
- ``lap640`` variance of its 3x3 Laplacian;
- ``dx320``, ``lap320`` the same after a further 2x area downscale (320 px);
- ``noise`` Immerkaer's fast noise estimate (sigma, 0-255 units) at 640 px;
- ``sat`` mean HSV saturation, 0-255;
- ``slope`` slope of the radially averaged power spectrum in log-log (natural images: about -2);
- ``hist`` Bhattacharyya distance of the 8x8x8 colour histogram to the pooled real frames (0 = same);
- ``size%`` the median relative target size sqrt(w h) / sqrt(W H) of the truth box, %: for a real clip over
  its annotated frames, for a scene over ``--size-samples`` truth boxes spread over its duration (placed
  vehicle; no image rendered for them) or over every frame flown (``--closed-loop``); a scene that declares
  the range it is built for (``relative_size_pct``) shows it after the figure.

Frames are the clean renders: the scenes' image degradations (sensor noise,
JPEG) are not applied, so detail has to come from structure.
``night_low_light`` is compared with its own dark reference: the real frames
darkened by the scene's exposure (the ratio of its mean brightness to the
daylight scenes'), as a camera at that exposure would record them.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401

TARGETS = {"dx640": 3.1, "lap640": 330.0, "dx320": 3.5, "lap320": 430.0}  # lower bounds (issue 10)
NOISE_MAX = 5.0  # upper bound on Immerkaer's estimate
BASE_SCENES = ("chase_car", "person_walk", "drone_chase")
DARK_SCENES = ("night_low_light",)
_IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


@dataclass(frozen=True)
class Stats:
    """Per-image statistics (see the module docstring for units)."""

    dx640: float
    lap640: float
    dx320: float
    lap320: float
    noise: float
    sat: float
    slope: float
    hist: np.ndarray  # (512,) normalised 8x8x8 BGR histogram


def to_width(img: np.ndarray, width: int = 640) -> np.ndarray:
    """Resize a BGR image to ``width`` px, keeping the aspect ratio (area filter when shrinking)."""
    h, w = img.shape[:2]
    if w == width:
        return img
    interp = cv2.INTER_AREA if w > width else cv2.INTER_CUBIC
    return cv2.resize(img, (width, int(round(h * width / w))), interpolation=interp)


def _grad_lap(grey: np.ndarray) -> tuple[float, float]:
    dx = float(np.mean(np.abs(np.diff(grey, axis=1))))
    lap = float(cv2.Laplacian(grey, cv2.CV_32F, ksize=1).var())
    return dx, lap


def immerkaer_sigma(grey: np.ndarray) -> float:
    """Immerkaer (1996) fast noise variance estimate, returned as sigma in grey levels."""
    h, w = grey.shape
    conv = cv2.filter2D(grey, cv2.CV_32F, _IMMERKAER)[1:-1, 1:-1]
    return float(np.sqrt(np.pi / 2) * np.abs(conv).sum() / (6.0 * (w - 2) * (h - 2)))


def spectrum_slope(grey: np.ndarray) -> float:
    """Slope of log radially-averaged power vs log spatial frequency over 4-160 cycles/image (640 px)."""
    h, w = grey.shape
    win = np.outer(np.hanning(h), np.hanning(w)).astype(np.float32)
    f = np.fft.fftshift(np.fft.fft2((grey - grey.mean()) * win))
    power = np.abs(f) ** 2
    yy, xx = np.indices((h, w))
    r = np.hypot((yy - h / 2) * (w / h), xx - w / 2).astype(int)  # cycles per image width
    radial = np.bincount(r.ravel(), power.ravel()) / np.maximum(np.bincount(r.ravel()), 1)
    k = np.arange(4, min(160, w // 2 - 1))
    return float(np.polyfit(np.log(k), np.log(radial[k] + 1e-9), 1)[0])


def image_stats(bgr: np.ndarray) -> Stats:
    """Statistics of one BGR uint8 image (any size; resized to 640 px width first)."""
    img = to_width(bgr, 640)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32)
    dx640, lap640 = _grad_lap(grey)
    half = cv2.resize(grey, (grey.shape[1] // 2, grey.shape[0] // 2), interpolation=cv2.INTER_AREA)
    dx320, lap320 = _grad_lap(half)
    sat = float(cv2.cvtColor(img, cv2.COLOR_BGR2HSV)[..., 1].mean())
    hist = cv2.calcHist([img], [0, 1, 2], None, [8, 8, 8], [0, 256] * 3).ravel()
    return Stats(dx640=dx640, lap640=lap640, dx320=dx320, lap320=lap320, noise=immerkaer_sigma(grey), sat=sat,
                 slope=spectrum_slope(grey), hist=hist / hist.sum())


def hist_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(cv2.compareHist(a.astype(np.float32), b.astype(np.float32), cv2.HISTCMP_BHATTACHARYYA))


def relative_sizes(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Relative target size sqrt(w h) / sqrt(W H) of each box, % (NaN for a missing box).

    Parameters
    ----------
    boxes : ndarray, shape (N, 4)
        x, y, w, h per frame, px.
    width, height : int
        Image size, px.
    """
    b = np.asarray(boxes, float).reshape(-1, 4)
    return 100.0 * np.sqrt(b[:, 2] * b[:, 3]) / math.sqrt(width * height)


def real_relative_sizes(root: Path) -> dict[str, float]:
    """Median relative target size of each annotated sequence in ``root`` (a UAV123 layout), %."""
    from tracker.benchmark import load_dataset
    from tracker.benchmark.dataset import read_frame

    out = {}
    for seq in load_dataset(root):
        h, w = read_frame(seq.frame_paths[0], seq.where(0)).shape[:2]
        out[seq.name] = float(np.nanmedian(relative_sizes(seq.ground_truth, w, h)))
    return out


def scene_relative_size(world, samples: int) -> float:
    """Median relative target size over ``samples`` truth boxes of the vehicle placed at the standoff, %.

    The instants are spread over the scene's duration like the compared frames'; only the truth is
    measured (no image), so many instants cost little. ``world`` is the scene's :class:`sim.world.World`.
    """
    from sim.sensors.camera import intrinsics_of
    from sim.sensors.truth import GroundTruth
    from sim.world import place_behind_target

    cfg = world.cfg
    K = intrinsics_of(cfg)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, K,
                        visibility=cfg.truth.visibility)
    boxes = []
    try:
        for t in np.linspace(2.0, cfg.duration_s - 2.0, samples):
            place_behind_target(world, float(t))
            pos, rot = world.camera_pose()
            boxes.append(truth.measure(world.data, pos, rot, world.target_state(float(t)), visibility=False).box)
    finally:
        truth.close()
    return float(np.nanmedian(relative_sizes(np.array(boxes), K.width, K.height)))


def expand_scene_names(spec: str) -> list[str]:
    """Scene names from a comma-separated list in which a group's name (``uav123``) stands for its scenes."""
    from scenes.loader import SCENE_GROUPS, list_scene_names

    names = []
    for s in (s for s in spec.split(",") if s):
        names += list_scene_names(s) if s in SCENE_GROUPS else [s]
    return names


def real_frames(root: Path, per_clip: int) -> dict[str, list[np.ndarray]]:
    """``per_clip`` frames spread evenly over every clip in ``root/data_seq``."""
    out = {}
    for clip in sorted(p for p in (root / "data_seq").iterdir() if p.is_dir()):
        files = sorted(clip.glob("*.jpg"))
        pick = np.linspace(0, len(files) - 1, per_clip).round().astype(int)
        out[clip.name] = [cv2.imread(str(files[i])) for i in pick]
    return out


def scene_frames(name: str, n: int, closed_loop: bool, size_samples: int = 0) -> tuple[list[np.ndarray], float]:
    """``n`` clean BGR frames spread over the scene's duration, and its median relative target size, %.

    The size is over every frame flown (``closed_loop``), else over ``size_samples`` placed truth boxes
    (:func:`scene_relative_size`; NaN when 0).
    """
    from scenes.loader import load_scene

    cfg = load_scene(name)
    if closed_loop:
        return _closed_loop_frames(cfg, n)
    from sim.sensors.camera import CameraRenderer
    from sim.world import World, place_behind_target

    world = World(cfg)
    cam = CameraRenderer.for_world(world, cfg.camera.width, cfg.camera.height)
    frames = []
    for t in np.linspace(2.0, cfg.duration_s - 2.0, n):
        place_behind_target(world, float(t))
        frames.append(cv2.cvtColor(cam.render(world.data), cv2.COLOR_RGB2BGR))
    cam.close()
    return frames, (scene_relative_size(world, size_samples) if size_samples > 0 else math.nan)


def _closed_loop_frames(cfg, n: int) -> tuple[list[np.ndarray], float]:
    """Fly the scene with the oracle tracker, keeping ``n`` evenly spaced frames (degradations off), and the
    median relative size of the truth boxes of every frame flown, %."""
    from dataclasses import replace

    from sim.loop.runner import ClosedLoop, RunOptions

    cfg = replace(cfg, disturbances=replace(cfg.disturbances, sensor_noise_std=0.0, jpeg_quality=0, exposure_gain=1.0))
    total = int(cfg.duration_s * cfg.rates.camera_hz)
    keep = set(np.linspace(total * 0.05, total - 1, n).round().astype(int).tolist())

    class Keep:
        frames: list[np.ndarray] = []
        boxes: list[np.ndarray] = []

        def on_frame(self, row, bgr, result):
            self.boxes.append(row.truth_box)
            if row.k in keep:
                self.frames.append(bgr.copy())

        def on_event(self, event):
            pass

        def close(self, error=None):
            pass

    obs = Keep()
    ClosedLoop(cfg, RunOptions(tracker="oracle"), observer=obs).run()
    size = float(np.nanmedian(relative_sizes(np.array(obs.boxes), cfg.camera.width, cfg.camera.height)))
    return obs.frames, size


def contact_sheet(frames: list[np.ndarray], labels: list[str], cols: int, width: int = 320) -> np.ndarray:
    """Frames resized to ``width`` px, labelled, on a grid of ``cols`` columns (BGR uint8)."""
    tiles = []
    for f, label in zip(frames, labels):
        h, w = f.shape[:2]
        if w * 3 > h * 4:  # wider than 4:3 (UAV123 is 16:9): crop the centre
            keep = int(round(h * 4 / 3))
            f = f[:, (w - keep) // 2:(w - keep) // 2 + keep]
        elif w * 3 < h * 4:
            keep = int(round(w * 3 / 4))
            f = f[(h - keep) // 2:(h - keep) // 2 + keep]
        t = cv2.resize(f, (width, width * 3 // 4), interpolation=cv2.INTER_AREA)
        cv2.putText(t, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(t, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(t)
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i:i + cols]) for i in range(0, len(tiles), cols)]
    return np.vstack(rows)


def _median(stats: list[Stats], field: str) -> float:
    return float(np.median([getattr(s, field) for s in stats]))


def _size_cell(size: float, declared: tuple[float, ...] = ()) -> str:
    """The ``size%`` column: the median relative size, and the declared range with '!' when outside it."""
    cell = "     -" if not math.isfinite(size) else f"{size:6.2f}"
    if declared:
        lo, hi = declared
        cell += f" [{lo:g}-{hi:g}]" + ("" if not math.isfinite(size) or lo <= size <= hi else "!")
    return cell


def _row(label: str, stats: list[Stats], ref_hist: np.ndarray, check: bool, size: str = "") -> str:
    cells = []
    ok = True
    for f in ("dx640", "lap640", "dx320", "lap320"):
        v = _median(stats, f)
        good = v >= TARGETS[f]
        ok &= good
        cells.append(f"{v:7.2f}{'' if not check else (' ' if good else '!')}" if f.startswith("dx")
                     else f"{v:7.0f}{'' if not check else (' ' if good else '!')}")
    noise = _median(stats, "noise")
    ok &= noise <= NOISE_MAX
    cells.append(f"{noise:5.2f}{'' if not check else (' ' if noise <= NOISE_MAX else '!')}")
    cells.append(f"{_median(stats, 'sat'):5.1f}")
    cells.append(f"{_median(stats, 'slope'):6.2f}")
    hist = np.mean([s.hist for s in stats], axis=0)
    cells.append(f"{hist_distance(hist, ref_hist):5.2f}")
    verdict = ("PASS" if ok else "FAIL") if check else ""
    return f"{label:26s} " + " ".join(cells) + (f" {size}" if size else "") + f"  {verdict}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="", help="comma-separated scene names or groups (uav123) "
                                                     "(default: every scene)")
    parser.add_argument("--frames", type=int, default=8, help="frames per scene")
    parser.add_argument("--real-frames", type=int, default=12, help="frames per real clip")
    parser.add_argument("--closed-loop", action="store_true", help="fly the oracle loop instead of placing the vehicle")
    parser.add_argument("--size-samples", type=int, default=60,
                        help="placed truth boxes per scene for its median relative target size (0: off)")
    parser.add_argument("--save", type=Path, default=None, help="write the compared frames as PNG under this folder")
    parser.add_argument("--sheets", type=Path, default=None,
                        help="write a contact sheet per scene (<scene>.png) and a strip of real frames (uav123_real.png)")
    args = parser.parse_args()

    from scenes.loader import list_scene_names

    names = expand_scene_names(args.scenes) or list_scene_names()
    root = Path(os.environ.get("UAVTRACK_UAV123", Path(__file__).resolve().parents[1] / "../shared/data/uav123_10fps"))
    real = real_frames(root, args.real_frames)
    real_sizes = real_relative_sizes(root)
    if args.sheets:
        args.sheets.mkdir(parents=True, exist_ok=True)
        strip = [fr[len(fr) // 2] for fr in real.values()]
        cv2.imwrite(str(args.sheets / "uav123_real.png"), contact_sheet(strip, list(real), cols=len(strip)))
    real_stats = {clip: [image_stats(f) for f in fr] for clip, fr in real.items()}
    pooled = [s for v in real_stats.values() for s in v]
    ref_hist = np.mean([s.hist for s in pooled], axis=0)

    header = (f"{'source':26s} {'dx640':>8s} {'lap640':>8s} {'dx320':>8s} {'lap320':>8s} {'noise':>6s} "
              f"{'sat':>5s} {'slope':>6s} {'hist':>5s} {'size%':>6s}")
    print(f"targets: dx640 >= {TARGETS['dx640']}, lap640 >= {TARGETS['lap640']:.0f}, dx320 >= {TARGETS['dx320']}, "
          f"lap320 >= {TARGETS['lap320']:.0f}, noise <= {NOISE_MAX}; '!' marks a miss; medians over frames")
    print(f"mode: {'oracle closed loop' if args.closed_loop else 'vehicle placed at the standoff'}, "
          f"{args.frames} frames per scene, {args.real_frames} per real clip")
    print(header)
    for clip, st in real_stats.items():
        # a clip folder may hold several annotated sequences (truck4: truck4_1, truck4_2): their median
        clip_sizes = [v for k, v in real_sizes.items() if k == clip or k.startswith(clip + "_")]
        print(_row(f"real {clip}", st, ref_hist, check=False,
                   size=_size_cell(float(np.median(clip_sizes)) if clip_sizes else math.nan)))
    print(_row("real (all clips)", pooled, ref_hist, check=False,
               size=_size_cell(float(np.median(list(real_sizes.values()))) if real_sizes else math.nan)))
    print("real median relative target size per annotated sequence, %: "
          + ", ".join(f"{k} {v:.1f}" for k, v in sorted(real_sizes.items(), key=lambda kv: kv[1])))
    real_mean_grey = float(np.mean([cv2.cvtColor(to_width(f), cv2.COLOR_BGR2GRAY).mean()
                                    for fr in real.values() for f in fr]))
    day_grey = []
    dark: dict[str, list[np.ndarray]] = {}
    from scenes.loader import load_scene

    sizes: dict[str, str] = {}
    for name in names:
        frames, size = scene_frames(name, args.frames, args.closed_loop, args.size_samples)
        sizes[name] = _size_cell(size, load_scene(name).relative_size_pct)
        if args.sheets:
            cv2.imwrite(str(args.sheets / f"{name}.png"), contact_sheet(frames, [f"{name} {k + 1}/{len(frames)}" for k in
                                                                                range(len(frames))], cols=3))
        if args.save:
            (args.save / name).mkdir(parents=True, exist_ok=True)
            for k, f in enumerate(frames):
                cv2.imwrite(str(args.save / name / f"{k:03d}.png"), f)
        if name in DARK_SCENES:
            dark[name] = frames
            continue
        day_grey += [float(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).mean()) for f in frames]
        print(_row(name, [image_stats(f) for f in frames], ref_hist, check=True, size=sizes[name]), flush=True)
    for name, frames in dark.items():
        gain = float(np.mean([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).mean() for f in frames])) / real_mean_grey
        ref = {clip: [image_stats(np.clip(f.astype(np.float32) * gain, 0, 255).astype(np.uint8)) for f in fr]
               for clip, fr in real.items()}
        pooled_dark = [s for v in ref.values() for s in v]
        ref_dark_hist = np.mean([s.hist for s in pooled_dark], axis=0)
        print(_row(f"real x{gain:.2f} (dark ref)", pooled_dark, ref_dark_hist, check=False))
        print(_dark_row(name, [image_stats(f) for f in frames], ref, ref_dark_hist, sizes[name]))
    return 0


def _dark_row(name: str, stats: list[Stats], ref: dict[str, list[Stats]], ref_hist: np.ndarray, size: str = "") -> str:
    """A dark scene passes where it reaches the least detailed darkened real clip (per-clip medians) on every measure."""
    line = _row(name, stats, ref_hist, check=False, size=size)
    floors = {f: min(_median(v, f) for v in ref.values()) for f in TARGETS}
    misses = [f"{f} {_median(stats, f):.2f} < {floors[f]:.2f}" for f in TARGETS if _median(stats, f) < floors[f]]
    if _median(stats, "noise") > NOISE_MAX:
        misses.append("noise")
    return line + ("  PASS (vs dark ref floor)" if not misses else "  FAIL vs dark ref floor: " + ", ".join(misses))


if __name__ == "__main__":
    sys.exit(main())
