"""Installed-distribution metadata without pip: a ``.dist-info`` folder that ``importlib.metadata`` finds on a path."""

from __future__ import annotations

from pathlib import Path

from tracker.specs import ENTRY_POINT_GROUP


def write_dist_info(root: Path, name: str, version: str, trackers: dict[str, str]) -> Path:
    """Make ``root/<name>-<version>.dist-info`` registering ``trackers`` (entry-point name -> ``module:attr``).

    Putting ``root`` on ``sys.path`` (or ``PYTHONPATH``) makes the distribution
    look installed: its entry points are what ``pip install`` would register.
    Returns ``root``.
    """
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = [f"[{ENTRY_POINT_GROUP}]"] + [f"{k} = {v}" for k, v in trackers.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return root
