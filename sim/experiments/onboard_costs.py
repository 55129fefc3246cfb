"""One onboard cost model per sweep: each tracker's per-frame cost, calibrated once before its runs.

A sweep whose scene flies ``onboard.timing = "compute"`` without a
``cost_ms`` would otherwise calibrate every run on its own, so its runs, and
the two sides of each pair, would fly slightly different costs. Instead
:func:`sweep_costs` calibrates each tracker once, on the base scene with the
first parameter set that needs it and the first seed
(:func:`sim.loop.calibration.calibrate_cost_ms`), and every run of that
tracker gets the same ``cost_ms`` as an override at execution
(:func:`sim.experiments.sweep.execute`), outside its run id. The costs are
kept in ``OUT/calibration.json``: a resumed or extended sweep reuses them, so
all its runs share one cost model, and the sweep's ``summary.json`` and
report record it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from scenes.config import SceneConfig
from scenes.loader import SceneError, load_scene

FILE = "calibration.json"


def needs_cost(cfg: SceneConfig) -> bool:
    """Whether a run of ``cfg`` would calibrate the tracker's cost before its flight."""
    return cfg.onboard.timing == "compute" and cfg.onboard.cost_ms == 0


def read_costs(out: Path) -> dict | None:
    """``OUT/calibration.json``, or None when there is none.

    Raises
    ------
    SceneError
        The file is there but unreadable: the sweep would otherwise mix two cost models.
    """
    path = Path(out) / FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        if not isinstance(data.get("cost_ms"), dict):
            raise ValueError("no cost_ms table")
        return data
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SceneError(f"{path}: unreadable onboard calibration ({exc}); the sweep's runs so far flew its costs, "
                         "so it is not replaced: restore it, or remove it and the runs to start afresh") from None


def sweep_costs(sweep, out: Path, cn_table="auto") -> dict | None:
    """Each tracker's calibrated cost, ms, for the sweep's runs that need one (None when none do).

    Trackers already in ``OUT/calibration.json`` keep their cost; the others
    are calibrated now and added to it.

    Returns
    -------
    dict or None
        The calibration record: ``cost_ms`` ({tracker: ms}), ``scene``,
        ``params`` and ``seed`` (where it was measured), ``frames`` and
        ``warmup``; ``failed`` ({tracker: one line}) names the trackers that
        failed while calibrated.
    """
    from sim.loop.calibration import calibrate_cost_ms
    from tracker.errors import TrackerFailed

    out = Path(out)
    cell = None
    for params in sweep.param_sets:
        cfg = load_scene(sweep.base_scene, {**dict(params), "seed": sweep.seeds[0]})
        if needs_cost(cfg):
            cell = params
            break
    if cell is None:
        return None
    data = read_costs(out) or {"scene": sweep.base_scene, "params": dict(cell), "seed": sweep.seeds[0],
                               "frames": cfg.onboard.calibration_frames, "warmup": cfg.onboard.calibration_warmup,
                               "cost_ms": {}}
    missing = [t for t in sweep.trackers if t not in data["cost_ms"]]
    for tracker in missing:
        try:
            data["cost_ms"][tracker] = calibrate_cost_ms(cfg, tracker, cn_table=cn_table)
            data.get("failed", {}).pop(tracker, None)
        except TrackerFailed as exc:  # no cost: each of its runs calibrates again and ends tracker_failed
            data.setdefault("failed", {})[tracker] = str(exc)
        _write(out / FILE, data)  # each as it is measured: a stopped sweep keeps the ones it has
    return data


def _write(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)
