"""The offline benchmark's rerun log: frames, truth and every tracker's box, maps and PSRM.

Sequences follow each other on the ``frame`` timeline; ``sequence`` events
mark where each starts. Each frame is logged once, by the first tracker that
reaches it, and encoded on the calling thread (the benchmark is not real
time). With a video codec each sequence starts on a keyframe.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sim.rerun import paths
from sim.rerun.blueprint import bench_blueprint
from sim.rerun.sinks import RerunSinks, open_recording
from sim.rerun.video import VideoEncoder, VideoOptions, jpeg_bytes, map_image, open_video_encoder, warn_fallback
from tracker.benchmark.metrics import center_errors

JPEG_QUALITY = 70  # benchmark frames as JPEG (UAV123 frames are 1280x720 photographs)
FRAME_RATE_HZ = 30.0  # sequences state none; it only sets the keyframe interval in frames


class BenchLogger:
    """Observer of :func:`tracker.benchmark.runner.run_benchmark` that logs to rerun.

    Parameters
    ----------
    sinks : RerunSinks
    tracker_names : list of str
        In the order the benchmark runs them (each gets a colour).
    video : VideoOptions
        The frames' codec (``jpeg_quality`` is not used: benchmark frames are
        logged at :data:`JPEG_QUALITY`).
    """

    def __init__(self, sinks: RerunSinks, tracker_names: list[str], video: VideoOptions = VideoOptions()) -> None:
        self._video_opts = video
        self._recording = open_recording("uavtrack-bench", sinks, lambda: bench_blueprint(tracker_names))
        self.rec = self._recording.rec
        self._offset = 0
        self._frames: list[np.ndarray] = []
        self._gt = None
        self._logged_frames: set[int] = set()
        self._colors = {n: paths.BENCH_PALETTE[i % len(paths.BENCH_PALETTE)] for i, n in enumerate(tracker_names)}
        self._video: VideoEncoder | None = None
        self._codec_logged = False
        self.fallback: str | None = None  # why the frames are JPEG although a video codec was asked for

    def start_sequence(self, seq, frames, start) -> None:
        """A new sequence: its frames (list of (H, W[, 3]) uint8), and the first frame with a box."""
        import rerun as rr

        self._finish_video()
        self._offset += len(self._frames)
        self._frames = frames
        self._gt = seq.ground_truth
        self._logged_frames = set()
        if self._video_opts.codec != "jpeg" and self.fallback is None and len(frames):
            h, w = frames[0].shape[:2]
            self._video, self.fallback = open_video_encoder(self._video_opts, w, h, fps=FRAME_RATE_HZ)
            warn_fallback(self.fallback)
            if self._video is not None and not self._codec_logged:
                self.rec.log(paths.BENCH_IMAGE, rr.VideoStream(codec=self._video.rerun_codec), static=True)
                self._codec_logged = True
        self.rec.set_time("frame", sequence=self._offset + start)
        self.rec.log(paths.EVENTS, rr.TextLog(f"sequence {seq.name}: {len(frames)} frames from frame {self._offset}"))

    def on_frame(self, tracker: str, index: int, result) -> None:
        """One tracker's result on frame ``index`` of the current sequence."""
        import rerun as rr

        rec = self.rec
        rec.set_time("frame", sequence=self._offset + index)
        gt = self._gt[index]
        if index not in self._logged_frames:
            self._logged_frames.add(index)
            self._log_frame(self._offset + index, self._frames[index])
            if np.all(np.isfinite(gt)):
                rec.log(paths.BENCH_TRUTH, rr.Boxes2D(mins=[[gt[0] - 1, gt[1] - 1]], sizes=[[gt[2], gt[3]]],
                                                      colors=[paths.TRUTH_COLOR], labels=["truth"]))
            else:
                rec.log(paths.BENCH_TRUTH, rr.Clear(recursive=False))
        x, y, w, h = result.box
        if all(math.isfinite(v) for v in (x, y, w, h)):
            rec.log(paths.bench_box(tracker), rr.Boxes2D(mins=[[x - 1, y - 1]], sizes=[[w, h]],
                                                         colors=[self._colors[tracker]], labels=[tracker]))
            if np.all(np.isfinite(gt)):
                err = float(center_errors(np.asarray([result.box]), gt[None])[0])
                rec.log(paths.bench_plot("center_error_px", tracker), rr.Scalars(err))
        for attr, name, _ in paths.TRACKER_MAPS:
            m = getattr(result, attr, None)
            if m is not None:
                rec.log(paths.bench_map(tracker, name), map_image(m))
        if math.isfinite(result.score):
            rec.log(paths.bench_plot("psrm", tracker), rr.Scalars(float(result.score)))

    def _log_frame(self, k: int, frame: np.ndarray) -> None:
        import rerun as rr

        if self._video is None:
            bgr = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            self.rec.log(paths.BENCH_IMAGE, rr.EncodedImage(contents=jpeg_bytes(bgr, JPEG_QUALITY),
                                                            media_type="image/jpeg"))
            return
        self._send(self._video.encode(frame, k))

    def _send(self, packets: list[tuple[int, bytes, bool]]) -> None:
        import rerun as rr

        for pts, data, key in packets:  # low delay: each packet belongs to the frame just given
            self.rec.set_time("frame", sequence=pts)
            self.rec.log(paths.BENCH_IMAGE, rr.VideoStream.from_fields(sample=data, is_keyframe=key))

    def _finish_video(self) -> None:
        if self._video is not None:
            self._send(self._video.encode(None, 0))
            self._video = None

    def close(self) -> None:
        """Flush the last sequence's video and close every sink (:class:`LogWriteError` if the file is not whole)."""
        self._finish_video()
        self._recording.close()

