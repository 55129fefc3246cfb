"""The rerun log read back: entity tree, one image per frame under the camera, boxes, blueprint, trails, a killed run."""

import collections
import json
import signal
import subprocess
import sys

import cv2
import numpy as np
import pytest
import rerun.chunk as rrc

from benchmarks.logging_cost import psnr

from sim.rerun import paths
from sim.rerun.loop_logger import RerunLogOptions

from .child_progress import Child

pytestmark = pytest.mark.rendering


def read_rrd(path):
    """{entity path: sorted frame indices with data}, the static entity paths, and the number of stored blueprints."""
    reader = rrc.RrdReader(str(path))
    frames = collections.defaultdict(list)
    statics = set()
    for chunk in reader.store().stream():
        batch = chunk.to_record_batch()
        if chunk.is_static:
            statics.add(chunk.entity_path)
            continue
        if "frame" in batch.schema.names:
            frames[chunk.entity_path].extend(batch.column("frame").to_pylist())
    return {k: sorted(v) for k, v in frames.items()}, statics, len(reader.blueprints())


def read_column(path, entity, suffix):
    """{frame: value} of the one temporal component of ``entity`` whose column name ends with ``suffix``."""
    out = {}
    for chunk in rrc.RrdReader(str(path)).store().stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        (name,) = [n for n in batch.schema.names if n.endswith(suffix)]
        out.update(zip(batch.column("frame").to_pylist(), batch.column(name).to_pylist()))
    return out


def image_entities(path):
    """Entity paths holding an encoded image or a video stream (temporal or static)."""
    found = set()
    for chunk in rrc.RrdReader(str(path)).store().stream():
        names = chunk.to_record_batch().schema.names
        if any(n.startswith(("EncodedImage:blob", "VideoStream:", "Image:buffer")) for n in names):
            found.add(chunk.entity_path)
    return found


def blueprint_views(path):
    """[(view kind, origin)] and the entity paths with a visible-time-range override, from the stored blueprint."""
    reader = rrc.RrdReader(str(path))
    views, ranged = [], set()
    for chunk in reader.store(store=reader.blueprints()[0]).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "ViewBlueprint:class_identifier" in names:
            kinds = batch.column("ViewBlueprint:class_identifier").to_pylist()
            origins = batch.column("ViewBlueprint:space_origin").to_pylist()
            views.extend((k[0], o[0]) for k, o in zip(kinds, origins) if k and o)
        if "VisibleTimeRanges:ranges" in names and any(batch.column("VisibleTimeRanges:ranges").to_pylist()):
            ranged.add(chunk.entity_path.split("/overrides", 1)[1].rsplit("/visualizers", 1)[0])
    return views, ranged


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory, cn_table_path):
    out = tmp_path_factory.mktemp("run")
    # --log-every-frame: the loop waits for the encoder, so the log must hold every frame (no drop on a busy machine)
    res = subprocess.run([sys.executable, "-m", "sim.cli", "run", "chase_car", "--duration", "3", "--out", str(out),
                          "--quiet", "--cn-table", str(cn_table_path), "--log-every-frame"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    return out


IMAGE = "/world/uav/gimbal/camera/image"


def test_entity_tree_and_blueprint(logged_run):
    rrd = logged_run / "run.rrd"
    frames, statics, n_blueprints = read_rrd(rrd)
    assert n_blueprints >= 1
    for path in ("/world", "/world/uav/gimbal/camera", "/world/static/static_ground", "/world/static/static_building",
                 "/world/static/static_vegetation", "/world/static/static_props", "/world/target/box", "/world/uav/body",
                 f"{IMAGE}/track", f"{IMAGE}/truth", "/world/trails/uav"):  # the last three: colours, labels, radii
        assert path in statics, path
    for path in ("/world/uav", "/world/uav/gimbal/camera", "/world/target", IMAGE, f"{IMAGE}/track",
                 f"{IMAGE}/truth", "/tracker/response", "/tracker/shifted", "/tracker/consistency",
                 "/plots/tracking/psrm", "/plots/tracking/h_k", "/plots/tracking/iou", "/plots/tracking/center_error_px",
                 "/plots/gimbal/error_deg", "/plots/gimbal/rate_dps", "/plots/chase/standoff_error_m",
                 "/plots/chase/target_speed_mps", "/plots/runtime/frame_ms", "/world/trails/uav", "/world/trails/target"):
        assert path in frames, path
    # the frame is logged once, under the camera with the Pinhole (so the 3-D frustum shows it too)
    assert {p for p in image_entities(rrd) if not p.startswith("/tracker/")} == {IMAGE}
    views, ranged = blueprint_views(rrd)
    assert ("2D", "world/uav/gimbal/camera") in views and ("3D", "world") in views
    assert ranged == {"/world/trails/uav", "/world/trails/target"}  # trails accumulate their segments


def test_the_summary_says_what_the_log_holds(logged_run):
    summary = json.loads((logged_run / "summary.json").read_text())
    log = summary["rerun_log"]
    assert log["image_codec"] == log["requested_codec"] == "av1" and log["codec_fallback"] is None
    assert log["frames"] == summary["frames"] == log["frames_logged"] and log["waits_for_encoder"] is True
    assert log["frames_dropped"] == 0 and log["maps_dropped"] == 0
    assert log["bytes"] == (logged_run / "run.rrd").stat().st_size and log["error"] is None
    assert log["image_size"] == [320, 240]  # the default: half the 640x480 camera
    _, statics, _ = read_rrd(logged_run / "run.rrd")
    assert IMAGE in statics  # the VideoStream's codec, logged once


def test_one_image_per_frame_and_boxes_on_every_frame(logged_run):
    rrd = logged_run / "run.rrd"
    frames, _, _ = read_rrd(rrd)
    summary = json.loads((logged_run / "summary.json").read_text())
    n = summary["frames"]
    assert n == 90 and summary["rerun_log"]["frames_dropped"] == 0  # 3 s at 30 Hz; the loop waited for the encoder
    assert frames[IMAGE] == list(range(n))  # each frame once, at its own frame time
    assert frames[f"{IMAGE}/truth"] == list(range(n))  # the target is always in view here
    assert frames[f"{IMAGE}/track"] == list(range(n))  # no track loss in this run
    # maps thinned to every MAP_EVERY frames from the first response (none on the init frame), none left out
    every = RerunLogOptions().map_every
    assert frames["/tracker/response"] == list(range(1, n, every))
    # one box per frame, in the logged image's pixels (half the camera's by default): the logged centre is the
    # 1-based truth box's centre, 0-based, times the scale
    truth_csv = np.genfromtxt(logged_run / "frames.csv", delimiter=",", names=True)
    centres = read_column(rrd, f"{IMAGE}/truth", "centers")
    for k in (0, n // 2, n - 1):
        x, y, w, h = (truth_csv[c][k] for c in ("truth_x", "truth_y", "truth_w", "truth_h"))
        assert len(centres[k]) == 1
        assert np.allclose(centres[k][0], [0.5 * (x - 1 + w / 2), 0.5 * (y - 1 + h / 2)], atol=1e-3)


def _static_component(path, entity, suffix):
    """The value of the one static component of ``entity`` whose column name ends with ``suffix``."""
    for chunk in rrc.RrdReader(str(path)).store().stream():
        if chunk.entity_path == entity and chunk.is_static:
            batch = chunk.to_record_batch()
            names = [n for n in batch.schema.names if n.endswith(suffix)]
            if names:
                return batch.column(names[0]).to_pylist()[0][0]  # the first row's one instance
    raise AssertionError(f"{entity}: no static {suffix}")


def test_default_log_is_half_size_and_its_boxes_land_on_the_truth(logged_run):
    """The frame is logged at 320x240 under a Pinhole of the camera's intrinsics scaled to it; the boxes follow.

    Under that geometry a camera-pixel point (u, v) lies at (u/2, v/2): the logged truth box's corners are the
    frames.csv truth box's corners halved, and the Pinhole projects a camera ray to the same place.
    """
    from scenes.loader import load_scene
    from sim.rerun.video_reader import read_logged_frames
    from sim.sensors.camera import intrinsics_of

    rrd = logged_run / "run.rrd"
    K = intrinsics_of(load_scene("chase_car"))
    assert (K.width, K.height) == (640, 480)
    decoded = read_logged_frames(rrd, wanted={0, 45, 89})
    assert all(img.shape == (240, 320, 3) for img in decoded.values())
    resolution = _static_component(rrd, "/world/uav/gimbal/camera", "resolution")
    assert resolution == [320.0, 240.0]
    # rerun stores image_from_camera column-major
    image_from_camera = np.asarray(_static_component(rrd, "/world/uav/gimbal/camera", "image_from_camera"),
                                   float).reshape(3, 3).T
    assert np.allclose(image_from_camera, np.diag([0.5, 0.5, 1.0]) @ K.K, rtol=1e-6)
    # a ray through camera pixel (u, v) projects through the logged Pinhole to (u/2, v/2)
    ray = np.linalg.solve(K.K, [123.4, 321.0, 1.0])
    p = image_from_camera @ ray
    assert np.allclose(p[:2] / p[2], [61.7, 160.5])
    truth_csv = np.genfromtxt(logged_run / "frames.csv", delimiter=",", names=True)
    centres = read_column(rrd, f"{IMAGE}/truth", "centers")
    halves = read_column(rrd, f"{IMAGE}/truth", "half_sizes")
    for k in range(len(truth_csv)):
        x, y, w, h = (truth_csv[c][k] for c in ("truth_x", "truth_y", "truth_w", "truth_h"))
        (cx, cy), (hw, hh) = centres[k][0], halves[k][0]
        # the box's 0-based corners in camera pixels are (x - 1, y - 1) and (x - 1 + w, y - 1 + h)
        assert np.allclose([cx - hw, cy - hh, cx + hw, cy + hh], 0.5 * np.array([x - 1, y - 1, x - 1 + w, y - 1 + h]),
                           atol=1e-3), k
    # and the picture agrees: the red car fills most of the logged truth box in the decoded 320x240 frame, and
    # the boxes one box-size left, right, above and below hold almost none of it (measured 0.60-0.69 against
    # <= 0.01; boxes left in camera pixels would sit at twice these coordinates, off the car)
    for k, img in decoded.items():
        bgr = img.astype(int)
        red = (bgr[..., 2] > 1.6 * bgr[..., 1]) & (bgr[..., 2] > 1.6 * bgr[..., 0]) & (bgr[..., 2] > 60)
        (cx, cy), (hw, hh) = centres[k][0], halves[k][0]

        def red_share(dx, dy):
            x0, y0 = max(0, round(cx - hw + dx)), max(0, round(cy - hh + dy))
            window = red[y0:max(y0, round(cy + hh + dy)), x0:max(x0, round(cx + hw + dx))]
            return window.mean() if window.size else 0.0

        assert red_share(0, 0) > 0.45, k
        assert max(red_share(dx, dy) for dx, dy in ((-2 * hw, 0), (2 * hw, 0), (0, -2 * hh), (0, 2 * hh))) < 0.1, k


def test_trails_log_one_new_segment_at_a_time(logged_run):
    """Linear growth: each trail row is the segment since the previous point, never the whole trail."""
    every = RerunLogOptions().trail_every
    strips = read_column(logged_run / "run.rrd", "/world/trails/uav", "strips")
    n = json.loads((logged_run / "summary.json").read_text())["frames"]
    assert sorted(strips) == list(range(every, n, every))
    assert all(len(row) == 1 and len(row[0]) == 2 for row in strips.values())
    ends = [strips[k][0] for k in sorted(strips)]
    assert all(np.allclose(a[1], b[0]) for a, b in zip(ends, ends[1:]))  # consecutive segments join


@pytest.mark.parametrize("codec", [None, "h264"])  # None: the default (AV1)
def test_sigterm_leaves_readable_rrd_up_to_the_kill(tmp_path, cn_table_path, codec):
    from sim.rerun.video_reader import read_logged_frames

    child = Child("run", "chase_car", "--duration", "60", "--out", str(tmp_path), "--cn-table", str(cn_table_path),
                  *(("--image-codec", codec) if codec else ()))
    seen = child.wait_for_frames(20)
    child.proc.send_signal(signal.SIGTERM)
    code, _, err = child.finish()
    assert code == 143, err
    summary = json.loads((tmp_path / "summary.json").read_text())
    frames, _, _ = read_rrd(tmp_path / "run.rrd")
    assert seen <= summary["frames"] < 1800
    log = summary["rerun_log"]
    assert log["image_codec"] == log["requested_codec"] == (codec or "av1") and log["codec_fallback"] is None
    assert len(frames[IMAGE]) == log["frames_logged"] == summary["frames"] - log["frames_dropped"]
    # the video encoder was flushed at the stop: every logged sample decodes, up to the last frame logged
    decoded = read_logged_frames(tmp_path / "run.rrd")
    assert sorted(decoded) == frames[IMAGE] and max(decoded) <= summary["frames"] - 1


def test_sigkill_loses_at_most_a_block_or_two(tmp_path, cn_table_path):
    """The log is written out as the run goes (at block boundaries), not only by the batcher's 30 s backstop or at exit."""
    from sim.rerun.video_reader import read_logged_frames

    child = Child("run", "chase_car", "--duration", "60", "--out", str(tmp_path), "--cn-table", str(cn_table_path))
    seen = child.wait_for_frames(150)
    child.proc.kill()
    child.finish()
    block = RerunLogOptions().block_frames
    logged = sorted(read_logged_frames(tmp_path / "run.rrd"))  # no footer: read as a stream
    assert logged and logged == list(range(len(logged)))
    # a block boundary flushes what the encoder has logged (up to its queue behind); the flush itself takes a moment
    assert len(logged) >= seen - 2 * block - RerunLogOptions().video.queue_frames, (len(logged), seen)


def test_bench_rrd(tmp_path, uav123_root, cn_table_path):
    res = subprocess.run([sys.executable, "-m", "sim.cli", "bench", "--data", str(uav123_root), "--sequences",
                          "wakeboard10", "--trackers", "cpcf,srdcf", "--out", str(tmp_path), "--rrd",
                          str(tmp_path / "b.rrd"), "--quiet", "--cn-table", str(cn_table_path)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    frames, _, n_bp = read_rrd(tmp_path / "b.rrd")
    n = 157
    assert n_bp >= 1 and frames["/camera/image"] == list(range(n))
    # AV1 by default: each frame decodes back close to the sequence's own image
    from sim.rerun.video_reader import read_logged_frames
    from tracker.benchmark.dataset import load_dataset

    (seq,) = load_dataset(uav123_root, ["wakeboard10"])
    decoded = read_logged_frames(tmp_path / "b.rrd", paths.BENCH_IMAGE)
    assert sorted(decoded) == list(range(n))
    for k in (0, n // 2, n - 1):
        original = cv2.imread(str(seq.frame_paths[k]), cv2.IMREAD_COLOR)
        h, w = decoded[k].shape[:2]
        assert original.shape[0] - h in (0, 1) and original.shape[1] - w in (0, 1)  # cropped to even sizes only
        assert psnr(decoded[k], original[:h, :w]) > 28.0
    assert frames["/camera/image/cpcf"] == list(range(n)) and frames["/camera/image/srdcf"] == list(range(n))
    assert len(frames["/tracker/cpcf/response"]) == n - 1 and len(frames["/plots/psrm/cpcf"]) == n - 1
    assert np.all(np.diff(frames["/camera/image/truth"]) == 1)


def test_options_and_sinks_are_checked():
    from sim.rerun.blueprint import loop_blueprint
    from sim.rerun.sinks import RerunLogError, RerunSinks, open_recording
    from sim.rerun.video import VideoOptions

    with pytest.raises(RerunLogError, match="image_codec"):
        VideoOptions(codec="png")
    with pytest.raises(RerunLogError, match="av1_crf"):
        VideoOptions(av1_crf=64)
    with pytest.raises(RerunLogError, match="map_every"):
        RerunLogOptions(map_every=0)
    with pytest.raises(RerunLogError, match="no sink"):  # a stream without sinks would buffer every frame
        open_recording("t", RerunSinks(), loop_blueprint)
