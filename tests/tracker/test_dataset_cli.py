"""UAV123-layout reading, `uavtrack bench` outputs and its bad-input errors."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from sim.cli import main
from tracker.benchmark import load_dataset, read_boxes
from tracker.benchmark.dataset import check_jpeg_complete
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


def _bench(capfd, root, *extra, trackers="mil"):
    """``uavtrack bench`` in-process; returns (exit code, stderr lines). capfd also sees libjpeg's own stderr."""
    code = main(["bench", "--data", str(root), "--trackers", trackers, "--out", str(root / "out"), "--quiet", *extra])
    err = capfd.readouterr().err
    return code, [ln for ln in err.splitlines() if ln.strip()]


def _one_error_line(code, lines, *names):
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("uavtrack bench: error: "), lines
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def test_all_nan_annotation_is_refused_naming_the_file(tmp_path, capfd):
    _write_dataset(tmp_path)
    anno = tmp_path / "anno" / "toy.txt"
    anno.write_text("NaN,NaN,NaN,NaN\n" * 12)
    line = _one_error_line(*_bench(capfd, tmp_path), str(anno))
    assert "no usable box" in line and "'toy'" in line


@pytest.mark.parametrize("entry,match", [
    ({"folder": 5, "first_frame": 1, "last_frame": 12}, "toy.folder: expected a folder name (a string)"),
    ({"folder": "../../etc", "first_frame": 1, "last_frame": 12}, "toy.folder: '../../etc' is not usable"),
    ({"folder": "toy", "first_frame": True, "last_frame": 12}, "toy: invalid frame range first_frame=True"),
    ({"folder": "toy", "first_frame": 1}, "toy: needs folder, first_frame and last_frame"),
])
def test_bad_manifest_entry_names_file_and_key(tmp_path, capfd, entry, match):
    _write_dataset(tmp_path)
    (tmp_path / "sequences.json").write_text(json.dumps({"toy": entry}))
    _one_error_line(*_bench(capfd, tmp_path), str(tmp_path / "sequences.json"), match)


def test_sequence_names_cannot_escape_the_output_folder(tmp_path, capfd):
    _write_dataset(tmp_path)
    (tmp_path / "sequences.json").write_text(json.dumps({"../evil": {"folder": "toy", "first_frame": 1,
                                                                     "last_frame": 12}}))
    _one_error_line(*_bench(capfd, tmp_path), "sequence name: '../evil' is not usable")
    assert not (tmp_path / "evil.txt").exists() and not (tmp_path / "out").exists()


def test_truncated_jpeg_is_an_error_naming_the_file(tmp_path, capfd):
    _write_dataset(tmp_path)
    frame = tmp_path / "data_seq" / "toy" / "000010.jpg"
    data = frame.read_bytes()
    frame.write_bytes(data[: len(data) // 3])
    assert cv2.imread(str(frame)) is not None  # OpenCV alone decodes it silently: the check must not rely on it
    assert "Premature end of JPEG file" in capfd.readouterr().err  # libjpeg's warning, naming no file
    line = _one_error_line(*_bench(capfd, tmp_path), str(frame), "sequence 'toy', frame 10")
    assert "truncated JPEG" in line  # and no libjpeg "Premature end of JPEG file": capfd saw one line in all


def test_jpeg_end_marker_check():
    ok = cv2.imencode(".jpg", np.full((16, 16, 3), 128, np.uint8))[1].tobytes()
    check_jpeg_complete(ok[:2], ok[-64:], "f.jpg")
    padded = ok + b"\x00" * 40  # some encoders pad after the end-of-image marker
    check_jpeg_complete(padded[:2], padded[-64:], "f.jpg")
    with pytest.raises(DatasetError, match=r"f\.jpg: truncated JPEG"):
        check_jpeg_complete(ok[:2], ok[:-2][-64:], "f.jpg")
    png = cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes()
    check_jpeg_complete(png[:2], png[-64:], "f.jpg")  # not a JPEG: left to the decoder


def test_init_box_outside_the_frame_names_sequence_file_and_frame(tmp_path, capfd):
    _write_dataset(tmp_path)
    anno = tmp_path / "anno" / "toy.txt"
    lines = anno.read_text().splitlines()
    lines[0], lines[1] = "NaN,NaN,NaN,NaN", "5000,10,20,20"
    anno.write_text("\n".join(lines) + "\n")
    line = _one_error_line(*_bench(capfd, tmp_path), f"{anno}:2", "lies entirely outside the 320x240 frame",
                           "sequence 'toy', frame 2", "000002.jpg")
    assert "5000" in line


def test_frame_shape_change_names_the_frame(tmp_path, capfd):
    _write_dataset(tmp_path)
    frame = tmp_path / "data_seq" / "toy" / "000007.jpg"
    cv2.imwrite(str(frame), cv2.resize(cv2.imread(str(frame)), (160, 120)))
    line = _one_error_line(*_bench(capfd, tmp_path), str(frame), "sequence 'toy', frame 7")
    assert "(120, 160, 3) differs from the first frame's (240, 320, 3)" in line


def test_a_tracker_error_mid_sequence_is_its_failure_naming_sequence_and_frame(tmp_path, monkeypatch):
    from tracker.benchmark import runner
    from tracker.errors import TrackerInputError
    from tracker.result import TrackResult

    class Refuses:
        features = []

        def __init__(self):
            self.calls = 0

        def initialize(self, frame, box):
            return TrackResult(box=tuple(box), score=1.0)

        def update(self, frame):
            self.calls += 1
            if self.calls == 4:
                raise TrackerInputError("frame is empty (shape (0,))")
            return TrackResult(box=(1.0, 1.0, 2.0, 2.0), score=1.0)

    _write_dataset(tmp_path, first=3)
    from tracker.specs import TrackerSource

    # a plugin-style spec: classified by the stub, built by the real tracker.specs.build
    monkeypatch.setattr(runner, "classify_tracker",
                        lambda name: TrackerSource(spec=name, kind="module", origin=name, factory=Refuses))
    (seq,) = load_dataset(tmp_path)
    metrics = runner.run_benchmark([seq], ["fake"], tmp_path / "out", show_progress=False, log=lambda *_: None)
    # frames 3.. in the folder; initialised on the first, the 4th update is the 5th frame: 000007.jpg
    (failure,) = metrics["fake"]["failures"]
    assert failure["where"] == f"{tmp_path / 'data_seq' / 'toy' / '000007.jpg'}: sequence 'toy', frame 7: tracker fake"
    assert failure["reason"] == "update raised TrackerInputError: frame is empty (shape (0,))"
    assert metrics["fake"]["sequences"]["toy"]["frames"] == 12  # scored over the whole sequence, the rest failed
    boxes = read_boxes(tmp_path / "out" / "fake" / "toy.txt")
    assert np.isnan(boxes[4:]).all() and np.isfinite(boxes[:4]).all()


def test_bench_output_must_be_a_folder(tmp_path, capfd):
    _write_dataset(tmp_path)
    (tmp_path / "out").write_text("not a folder")
    _one_error_line(*_bench(capfd, tmp_path), f"{tmp_path / 'out'}: --out folder must be a folder")


def test_a_negative_annotation_size_names_file_and_line(tmp_path, capfd):
    _write_dataset(tmp_path)
    anno = tmp_path / "anno" / "toy.txt"
    lines = anno.read_text().splitlines()
    lines[4] = "100,90,-24,30"
    anno.write_text("\n".join(lines) + "\n")
    line = _one_error_line(*_bench(capfd, tmp_path, trackers="cpcf"), f"{anno}:5", "box 100,90,-24,30")
    assert "negative width or height" in line and "NaN,NaN,NaN,NaN" in line


@pytest.mark.parametrize("index", [0, 6])  # the frame the trackers start from, and one mid-sequence
def test_a_frame_too_small_to_track_in_is_refused_naming_the_file(tmp_path, capfd, index):
    _write_dataset(tmp_path)
    frame = tmp_path / "data_seq" / "toy" / f"{index + 1:06d}.jpg"
    cv2.imwrite(str(frame), np.full((1, 1, 3), 128, np.uint8))
    line = _one_error_line(*_bench(capfd, tmp_path, trackers="cpcf"), str(frame), "image is 1x1 px")
    assert "at least 32 px on each side" in line
    assert not (tmp_path / "out" / "cpcf" / "toy.txt").exists()  # nothing was tracked on it
