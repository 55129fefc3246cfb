"""Reading UAV123-layout data folders.

Layout: ``data_seq/<folder>/NNNNNN.jpg``, ``anno/<name>.txt`` (x,y,w,h per
frame, 1-based) and an optional ``sequences.json`` mapping each name to its
folder and frame range. Without the manifest every annotation file is one
sequence starting at frame 1 in the folder of the same name.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import DatasetError

_SPLIT = re.compile(r"[,\s]+")


@dataclass(frozen=True)
class Sequence:
    """One evaluation sequence.

    Attributes
    ----------
    name : str
    frame_paths : tuple of Path
        One image per frame, in order.
    ground_truth : ndarray, shape (N, 4), float64
        x, y, w, h per frame, 1-based; NaN rows mark frames without a target.
    """

    name: str
    frame_paths: tuple[Path, ...]
    ground_truth: np.ndarray

    def __len__(self) -> int:
        return len(self.frame_paths)

    def load_frames(self) -> list[np.ndarray]:
        """Decode every frame (BGR uint8, or gray for single-channel files)."""
        frames = []
        for path in self.frame_paths:
            img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise DatasetError(f"{path}: cannot decode image")
            if img.ndim == 3 and img.shape[2] == 4:
                img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
            if img.dtype != np.uint8:
                raise DatasetError(f"{path}: image dtype {img.dtype} is not 8-bit")
            frames.append(img)
        return frames


def read_boxes(path: Path) -> np.ndarray:
    """Parse an annotation or result file of x,y,w,h lines.

    Values may be separated by commas, tabs or spaces; ``NaN`` is allowed.

    Returns
    -------
    ndarray, shape (N, 4), float64

    Raises
    ------
    DatasetError
        Naming the file and line of the first malformed line.
    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read annotation file ({exc.strerror})") from None
    rows = []
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    for number, line in enumerate(lines, start=1):
        fields = [f for f in _SPLIT.split(line.strip()) if f]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise DatasetError(f"{path}:{number}: malformed box line {line.strip()!r} (expected x,y,w,h)") from None
        if len(values) != 4 or any(math.isinf(v) for v in values):
            raise DatasetError(f"{path}:{number}: malformed box line {line.strip()!r} (expected x,y,w,h)")
        rows.append(values)
    if not rows:
        raise DatasetError(f"{path}: annotation file is empty")
    return np.asarray(rows, dtype=np.float64)


def _manifest(root: Path) -> dict[str, dict]:
    path = root / "sequences.json"
    if not path.exists():
        return {p.stem: {"folder": p.stem, "first_frame": 1, "last_frame": None}
                for p in sorted((root / "anno").glob("*.txt"))}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}:{exc.lineno}: invalid JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected an object mapping sequence names to entries")
    for name, entry in data.items():
        if not isinstance(entry, dict) or not {"folder", "first_frame", "last_frame"} <= set(entry):
            raise DatasetError(f"{path}: entry {name!r} needs folder, first_frame and last_frame")
        if not all(isinstance(entry[k], int) for k in ("first_frame", "last_frame")) or not (
                1 <= entry["first_frame"] <= entry["last_frame"]):
            raise DatasetError(f"{path}: entry {name!r} has an invalid frame range")
    return data


def load_dataset(root: str | Path, names: list[str] | None = None) -> list[Sequence]:
    """Index a UAV123-layout folder.

    Parameters
    ----------
    root : path-like
        Folder holding ``data_seq/`` and ``anno/``.
    names : list of str, optional
        Sequences to keep, in this order; default all, sorted by name.

    Raises
    ------
    DatasetError
        For a missing folder, annotation file or frame, a malformed
        annotation line, or an unknown sequence name.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: data folder does not exist")
    for sub in ("data_seq", "anno"):
        if not (root / sub).is_dir():
            raise DatasetError(f"{root / sub}: missing folder (expected UAV123 layout: data_seq/ and anno/)")
    manifest = _manifest(root)
    if names is None:
        names = sorted(manifest)
    unknown = [n for n in names if n not in manifest]
    if unknown:
        raise DatasetError(f"{root}: unknown sequence(s) {', '.join(unknown)}; known: {', '.join(sorted(manifest))}")
    sequences = []
    for name in names:
        entry = manifest[name]
        anno_path = root / "anno" / f"{name}.txt"
        if not anno_path.exists():
            raise DatasetError(f"{anno_path}: annotation file missing")
        gt = read_boxes(anno_path)
        folder = root / "data_seq" / entry["folder"]
        if not folder.is_dir():
            raise DatasetError(f"{folder}: frame folder missing for sequence {name!r}")
        first = entry["first_frame"]
        last = entry["last_frame"] if entry["last_frame"] is not None else first + len(gt) - 1
        if last - first + 1 != len(gt):
            raise DatasetError(f"{anno_path}: {len(gt)} boxes for {last - first + 1} frames ({first}..{last})")
        paths = tuple(folder / f"{i:06d}.jpg" for i in range(first, last + 1))
        for i, p in enumerate(paths):
            if not p.is_file():
                raise DatasetError(f"{p}: frame missing (sequence {name!r}, frame {first + i})")
        sequences.append(Sequence(name=name, frame_paths=paths, ground_truth=gt))
    return sequences
