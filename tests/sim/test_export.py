"""uavtrack export: NaN boxes for hidden targets, the visible side file, and partial sequences that say so."""

import json
import math
import os
import signal
import time

import numpy as np
import pytest

import sim.experiments.export as export_mod
from sim.cli import main
from sim.experiments.export import annotation_line, export_sequence
from sim.loop.record import VISIBLE_MIN

from .child_progress import Child

pytestmark = pytest.mark.rendering

_SMALL = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}


def _counts(root, name):
    """(JPEGs, annotation lines, visible lines, manifest last_frame) of sequence ``name`` under ``root``."""
    jpegs = len(list((root / "data_seq" / name).glob("*.jpg")))
    anno = (root / "anno" / f"{name}.txt").read_text().splitlines()
    vis = (root / "anno" / "visible" / f"{name}.txt").read_text().splitlines()
    last = json.loads((root / "sequences.json").read_text())[name]["last_frame"]
    return jpegs, len(anno), len(vis), last


def test_annotation_lines_follow_the_closed_loop_scores_visibility_threshold():
    box = np.array([10.4, 20.6, 30.0, 40.0])
    assert annotation_line(box, 1.0) == "10,21,30,40"
    assert annotation_line(box, VISIBLE_MIN) == "10,21,30,40"  # scored by the closed loop: kept
    assert annotation_line(box, np.nextafter(VISIBLE_MIN, 0)) == "NaN,NaN,NaN,NaN"  # not scored: NaN
    assert annotation_line(box, math.nan) == "10,21,30,40"  # not measured: the box stands, as in the scores
    assert annotation_line(np.full(4, np.nan), 1.0) == "NaN,NaN,NaN,NaN"


def test_export_writes_nan_for_hidden_frames_and_bench_skips_them(tmp_path, monkeypatch):
    from scenes.loader import load_scene
    from sim.sensors.truth import GroundTruth
    from tracker.benchmark.dataset import load_dataset
    from tracker.benchmark.runner import run_benchmark

    # every third frame the target is hidden (5 % visible), one frame is at the threshold exactly
    fractions = iter([1.0, 0.05, 0.8, VISIBLE_MIN, 0.05, 0.9, 1.0, 0.05, 0.6, 1.0, 0.05, 1.0])
    monkeypatch.setattr(GroundTruth, "ray_visible_fraction", lambda self, data, cam_pos, *forward: next(fractions))
    cfg = load_scene("chase_car", _SMALL)
    res = export_sequence(cfg, tmp_path, frames=12)
    assert res.complete and res.frames == 12 and res.hidden == 4
    anno = (tmp_path / "anno" / "chase_car.txt").read_text().splitlines()
    vis = (tmp_path / "anno" / "visible" / "chase_car.txt").read_text().splitlines()
    assert [float(v) for v in vis] == [1.0, 0.05, 0.8, VISIBLE_MIN, 0.05, 0.9, 1.0, 0.05, 0.6, 1.0, 0.05, 1.0]
    hidden = [i for i, line in enumerate(anno) if line == "NaN,NaN,NaN,NaN"]
    assert hidden == [1, 4, 7, 10]
    assert _counts(tmp_path, "chase_car") == (12, 12, 12, 12)
    assert "complete" not in json.loads((tmp_path / "sequences.json").read_text())["chase_car"]
    # bench scores only the frames with a box: the hidden ones are not held against the tracker
    seqs = load_dataset(tmp_path)
    metrics = run_benchmark(seqs, ["mil"], tmp_path / "bench", show_progress=False, log=lambda *a: None)
    assert metrics["mil"]["sequences"]["chase_car"]["frames"] == 12 - len(hidden)


def test_a_diverging_export_says_so_exits_2_and_keeps_frames_and_boxes_together(tmp_path, capfd, monkeypatch):
    import scenes.loader as loader

    class FallingLoop(export_mod.ClosedLoop):
        def _build(self, *args):
            super()._build(*args)
            self.stack.mixer.mix = lambda thrust, torque: np.zeros(4)  # motors off: it falls

    monkeypatch.setattr(export_mod, "ClosedLoop", FallingLoop)
    real_load = loader.load_scene
    monkeypatch.setattr(loader, "load_scene", lambda name, over=None: real_load(name, {**_SMALL, **(over or {})}))
    # a longer earlier export of the same scene leaves frames that this one must not appear to own
    stale = tmp_path / "data_seq" / "chase_car"
    stale.mkdir(parents=True)
    for k in range(1, 301):
        (stale / f"{k:06d}.jpg").write_bytes(b"old")
    code = main(["export", "chase_car", "--frames", "240", "--out", str(tmp_path)])
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1, err
    assert "SimulationDiverged: crash into the ground" in err[0] and "partial sequence" in err[0], err
    jpegs, anno, vis, last = _counts(tmp_path, "chase_car")
    assert 10 < jpegs < 240 and jpegs == anno == vis == last, (jpegs, anno, vis, last)
    assert f"{jpegs} of 240 frames" in err[0]
    assert json.loads((tmp_path / "sequences.json").read_text())["chase_car"]["complete"] is False


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_mid_export_leaves_a_consistent_partial_sequence(tmp_path, sig, code):
    from scenes.loader import resolve_scene_path

    text = resolve_scene_path("chase_car").read_text()
    small = text.replace("width = 640\nheight = 480", "width = 160\nheight = 120").replace(
        "[environment]\n", "[environment]\ntexture_px = 256\n")
    assert small.count("160") and small.count("texture_px")
    scene = tmp_path / "scene" / "chase_car.toml"
    scene.parent.mkdir()
    scene.write_text(small)
    child = Child("export", str(scene), "--frames", "1800", "--out", str(tmp_path))
    frames = tmp_path / "data_seq" / "chase_car"
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and child.proc.poll() is None:
            if frames.is_dir() and len(os.listdir(frames)) >= 15:
                break
            time.sleep(0.05)
        child.proc.send_signal(sig)
        rc, out, err = child.finish()
    finally:
        if child.proc.poll() is None:
            child.proc.kill()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == code and len(lines) == 1 and "interrupted; partial sequence" in lines[0], (rc, err)
    assert "wrote" not in out
    jpegs, anno, vis, last = _counts(tmp_path, "chase_car")
    assert 15 <= jpegs < 1800 and jpegs == anno == vis == last and f"{jpegs} of 1800 frames" in lines[0]


def test_a_full_disk_during_export_names_the_path_and_exits_2(tmp_path, capfd, monkeypatch):
    import scenes.loader as loader

    real_load = loader.load_scene
    monkeypatch.setattr(loader, "load_scene", lambda name, over=None: real_load(name, {**_SMALL, **(over or {})}))
    frames = tmp_path / "data_seq" / "chase_car"
    frames.mkdir(parents=True)
    full = frames / "000006.jpg"
    full.symlink_to("/dev/full")  # writing here fails with ENOSPC, as on a full disk
    code = main(["export", "chase_car", "--frames", "20", "--out", str(tmp_path)])
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1 and f"{full}: No space left on device" in err[0], err
    assert "Traceback" not in "".join(err)
    # the five frames before it are kept and annotated; the one that failed is not counted
    assert _counts(tmp_path, "chase_car") == (5, 5, 5, 5)
