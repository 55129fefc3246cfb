"""UAV123-layout reading, `uavtrack bench` outputs and its bad-input errors."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from sim.cli import main
from tracker.benchmark import load_dataset, read_boxes
from tracker.errors import DatasetError

from .synthetic import moving_target_sequence


def _write_dataset(root, name="toy", folder="toy", n=12, manifest=True, first=1):
    frames, gt = moving_target_sequence(n_frames=n)
    (root / "data_seq" / folder).mkdir(parents=True)
    (root / "anno").mkdir(exist_ok=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(root / "data_seq" / folder / f"{first + i:06d}.jpg"), f, [cv2.IMWRITE_JPEG_QUALITY, 95])
    np.savetxt(root / "anno" / f"{name}.txt", gt, fmt="%d", delimiter=",")
    if manifest:
        (root / "sequences.json").write_text(json.dumps(
            {name: {"folder": folder, "first_frame": first, "last_frame": first + n - 1}}))
    return gt


def test_manifest_frame_range(tmp_path):
    _write_dataset(tmp_path, name="toy_2", folder="toy", first=5)
    (seq,) = load_dataset(tmp_path)
    assert seq.name == "toy_2" and seq.frame_paths[0].name == "000005.jpg" and len(seq) == 12


def test_without_manifest_one_sequence_per_annotation(tmp_path):
    _write_dataset(tmp_path, manifest=False)
    (seq,) = load_dataset(tmp_path)
    assert seq.frame_paths[0].name == "000001.jpg" and len(seq) == 12


def test_annotation_without_trailing_newline(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("1,2,3,4\n5,6,7,8")
    assert read_boxes(p).shape == (2, 4)
    p.write_text("1\t2\t3\t4\nNaN,NaN,NaN,NaN\n")
    assert np.isnan(read_boxes(p)[1]).all()


@pytest.mark.parametrize("line", ["1,2,3", "1,2,x,4", "1,2,3,4,5"])
def test_malformed_line_names_file_and_line(tmp_path, line):
    p = tmp_path / "a.txt"
    p.write_text(f"1,2,3,4\n{line}\n")
    with pytest.raises(DatasetError, match=r"a\.txt:2: malformed"):
        read_boxes(p)


def test_missing_frame_and_folder(tmp_path):
    _write_dataset(tmp_path)
    (tmp_path / "data_seq" / "toy" / "000007.jpg").unlink()
    with pytest.raises(DatasetError, match=r"000007\.jpg: frame missing"):
        load_dataset(tmp_path)
    with pytest.raises(DatasetError, match="data folder does not exist"):
        load_dataset(tmp_path / "nope")


def test_bench_writes_boxes_metrics_and_plots(tmp_path, capsys):
    gt = _write_dataset(tmp_path / "data")
    out = tmp_path / "out"
    code = main(["bench", "--data", str(tmp_path / "data"), "--trackers", "cpcf,srdcf,mil", "--out", str(out), "--quiet"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"cpcf", "srdcf", "mil"}
    for name in metrics:
        seq = metrics[name]["sequences"]["toy"]
        assert set(seq) == {"precision", "auc", "fps", "frames"} and seq["frames"] == len(gt)
        assert set(metrics[name]["mean"]) == {"precision", "auc", "fps"}
        assert read_boxes(out / name / "toy.txt").shape == gt.shape
    assert metrics["cpcf"]["sequences"]["toy"]["precision"] == 1.0
    assert "fhog" in metrics["cpcf"]["features"]
    assert (out / "precision.png").stat().st_size > 1000 and (out / "success.png").stat().st_size > 1000
    assert "decode" in json.loads((out / "timing.json").read_text())


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True, text=True, timeout=300)


def test_cli_bad_annotation_is_one_line_exit_2(tmp_path):
    _write_dataset(tmp_path)
    anno = tmp_path / "anno" / "toy.txt"
    lines = anno.read_text().splitlines()
    lines[3] = "12,oops,4"
    anno.write_text("\n".join(lines))
    res = _cli("bench", "--data", str(tmp_path), "--out", str(tmp_path / "o"), "--quiet")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "toy.txt:4" in res.stderr
    assert "Traceback" not in res.stderr


def test_cli_missing_folder_and_unknown_tracker(tmp_path):
    res = _cli("bench", "--data", str(tmp_path / "missing"), "--quiet")
    assert res.returncode == 2 and "does not exist" in res.stderr and "Traceback" not in res.stderr
    _write_dataset(tmp_path)
    res = _cli("bench", "--data", str(tmp_path), "--trackers", "cpcf,bogus", "--quiet")
    assert res.returncode == 2 and "bogus" in res.stderr
