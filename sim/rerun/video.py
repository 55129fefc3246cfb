"""The camera frames as logged: AV1 or H.264 video through PyAV, or JPEG, encoded off the loop's thread.

The reader that decodes them back is :mod:`sim.rerun.video_reader`.

AV1 (SVT-AV1, ``libsvtav1`` in PyAV's wheels) is the default: rerun's
``VideoStream`` takes its samples and both rerun viewers decode it without
anything installed (the web viewer through the browser's WebCodecs, the
native one with its own decoder). H.264 is as small but rerun's native
viewer decodes it with an external ``ffmpeg``; JPEG needs nothing at all and
costs ~5x the bytes.

Both video encoders run in low-delay mode: one packet out per frame in, no
frame reordering (rerun's ``VideoStream`` takes no B-frames), a keyframe each
``keyframe_s``. A live viewer sees each frame as it is made and seeking
decodes at most one keyframe interval.

The frames may be logged smaller than rendered (:func:`logged_size`,
:func:`shrink`): the encoder's cost goes with the pixels it is given.
"""

from __future__ import annotations

import math
import os
import queue
import threading
import time
import warnings
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np

from sim.rerun import paths
from sim.rerun.sinks import RerunLogError

if TYPE_CHECKING:
    import rerun as rr

IMAGE_CODECS = ("av1", "jpeg", "h264")
ImageCodec = Literal["av1", "jpeg", "h264"]
MAP_JPEG_QUALITY = 70  # the colour-mapped tracker maps (small: feature resolution)
_AVCOL_SMPTE170M = 6  # BT.601 primaries, transfer and matrix: what OpenCV's BGR->I420 conversion computes
_AVCOL_RANGE_MPEG = 1  # limited range (Y in 16-235), likewise


class VideoOptionsError(RerunLogError):
    """A video option out of its range."""


@dataclass(frozen=True, kw_only=True)
class VideoOptions:
    """How the camera frames are encoded, and how far the encoder may lag the loop."""

    codec: ImageCodec = "av1"  # "av1": VideoStream (SVT-AV1); "h264": VideoStream (x264); "jpeg": EncodedImage
    av1_crf: int = 40  # SVT-AV1 constant rate factor, 1-63 (lower = better, larger); 40: a 60 s 320x240 log ~9 MB
    av1_preset: int = 12  # SVT-AV1 speed preset, 0-13 (higher = faster, larger)
    h264_crf: int = 28  # x264 constant rate factor, 0-51
    jpeg_quality: int = 45  # 1-100; Huffman-optimised
    keyframe_s: float = 2.0  # keyframe interval of both video codecs, s
    queue_frames: int = 8  # frame buffers the encoder may lag behind the loop
    max_wait_frames: float = 0.0  # the most on_frame waits for a free buffer, frame intervals; then the frame is
    #                                left out of the log and counted (0: never wait; math.inf: never drop, e.g. tests)
    encoder_nice: int = 5  # the encoder thread's priority below the loop's, nice steps (0-19; Linux)

    def __post_init__(self) -> None:
        if self.codec not in IMAGE_CODECS:
            raise VideoOptionsError(f"image_codec: {self.codec!r} is not one of {', '.join(IMAGE_CODECS)}")
        for name, lo, hi in (("av1_crf", 1, 63), ("av1_preset", 0, 13), ("h264_crf", 0, 51), ("jpeg_quality", 1, 100)):
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise VideoOptionsError(f"{name}: must be in {lo}-{hi}, got {value}")
        if not (math.isfinite(self.keyframe_s) and 0 < self.keyframe_s <= 60):
            raise VideoOptionsError(f"keyframe_s: must be in (0, 60] s, got {self.keyframe_s}")
        if not 0 <= self.encoder_nice <= 19:
            raise VideoOptionsError(f"encoder_nice: must be in 0-19, got {self.encoder_nice}")
        if self.queue_frames < 1:
            raise VideoOptionsError(f"queue_frames: must be >= 1, got {self.queue_frames}")
        if not self.max_wait_frames >= 0:
            raise VideoOptionsError(f"max_wait_frames: must be >= 0, got {self.max_wait_frames}")


def logged_size(width: int, height: int, scale: float) -> tuple[int, int]:
    """The (width, height) a ``width`` x ``height`` frame is logged at for a size ``scale`` in (0, 1], px.

    Both are even (4:2:0 chroma needs them) and at least 16 px (the video
    encoders' floor); ``scale`` 1 keeps the frame's own size (an odd one is
    then cropped by the encoder, as before).
    """
    if scale >= 1.0:
        return width, height
    return (max(16, 2 * round(width * scale / 2)), max(16, 2 * round(height * scale / 2)))


def shrink(bgr: np.ndarray, size: tuple[int, int], dst: np.ndarray | None = None) -> np.ndarray:
    """``bgr`` (H, W, 3) uint8 resized to ``size`` = (w, h) px by pixel-area averaging (the log's one filter).

    Area averaging maps the frame's edges onto the smaller frame's edges, so
    a point at camera pixel coordinate x lies at x * w / W in the result.
    Written into ``dst`` (h, w, 3) uint8 when given.
    """
    if bgr.shape[1] == size[0] and bgr.shape[0] == size[1]:
        if dst is None:
            return bgr.copy()
        np.copyto(dst, bgr)
        return dst
    return cv2.resize(bgr, size, dst=dst, interpolation=cv2.INTER_AREA)


def jpeg_bytes(bgr: np.ndarray, quality: int, optimize: bool = False) -> bytes:
    """JPEG-encode a BGR (or gray) image with OpenCV (several times faster than ``rr.Image.compress``).

    ``optimize`` builds Huffman tables for this image: ~10 % smaller at the
    same quality for about twice the encoding time.
    """
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_OPTIMIZE, int(optimize)])
    if not ok:
        raise RuntimeError(f"JPEG encoding of a {bgr.shape} image failed")
    return buf.tobytes()


def map_image(values: np.ndarray) -> "rr.EncodedImage":
    """A tracker map, shape (H, W), colour-mapped and JPEG-encoded."""
    import rerun as rr

    bgr = cv2.cvtColor(paths.colormap(values), cv2.COLOR_RGB2BGR)
    # optimised Huffman tables: a 50x50 map takes ~670 bytes instead of ~990 (the tables dominate so small a JPEG)
    return rr.EncodedImage(contents=jpeg_bytes(bgr, MAP_JPEG_QUALITY, optimize=True), media_type="image/jpeg")


class VideoEncoder:
    """AV1 or H.264 through PyAV in low-delay mode: each frame in gives its packet out at once.

    Frames are cropped to even width and height (4:2:0 chroma needs them).

    Parameters
    ----------
    codec : {"av1", "h264"}
    width, height : int
        Frame size, px.
    fps : float
        Frame rate, Hz (the keyframe interval is counted in frames).
    options : VideoOptions

    Raises
    ------
    ImportError
        PyAV is not installed.
    av.error.FFmpegError, ValueError
        The encoder cannot be opened (not in this FFmpeg build, or refuses the settings).
    """

    def __init__(self, codec: str, width: int, height: int, fps: float, options: VideoOptions) -> None:
        import av

        self._av = av
        self.codec = codec
        self.width, self.height = width - width % 2, height - height % 2
        if self.width < 16 or self.height < 16:
            raise ValueError(f"{codec}: a {width}x{height} frame is too small to encode")
        gop = max(1, round(options.keyframe_s * fps))
        if codec == "av1":
            # Silence SVT-AV1's banner (a dozen lines on stderr per encoder); read when the encoder opens.
            os.environ.setdefault("SVT_LOG", "1")
            ctx = av.CodecContext.create("libsvtav1", "w")
            # rtc: SVT-AV1's real-time mode (low-delay prediction, no lookahead); lp=1: about one core
            ctx.options = {"preset": str(options.av1_preset), "crf": str(options.av1_crf),
                           "svtav1-params": f"rtc=1:lp=1:keyint={gop}"}
        elif codec == "h264":
            ctx = av.CodecContext.create("libx264", "w")
            ctx.thread_count = 1  # the loop owns the other core
            # scenecut=0: keyframes only on the interval (a moving pattern would otherwise start them every few frames)
            ctx.options = {"preset": "veryfast", "tune": "zerolatency", "crf": str(options.h264_crf),
                           "x264-params": "scenecut=0"}
        else:
            raise ValueError(f"VideoEncoder: {codec!r} is not a video codec")
        ctx.width, ctx.height, ctx.pix_fmt = self.width, self.height, "yuv420p"
        rate = Fraction(fps).limit_denominator(1001)
        ctx.framerate, ctx.time_base = rate, 1 / rate  # pts count frames
        ctx.gop_size = gop
        ctx.max_b_frames = 0  # rerun's VideoStream does not take B-frames
        ctx.color_primaries = ctx.color_trc = ctx.colorspace = _AVCOL_SMPTE170M
        ctx.color_range = _AVCOL_RANGE_MPEG
        ctx.open()  # fails here, not at the first frame, when the encoder is missing or refuses the settings
        self.ctx = ctx
        self._yuv = np.empty((self.height * 3 // 2, self.width), np.uint8)

    @property
    def rerun_codec(self):
        """The ``rr.VideoCodec`` of the samples."""
        import rerun as rr

        return rr.VideoCodec.AV1 if self.codec == "av1" else rr.VideoCodec.H264

    def encode(self, bgr: np.ndarray | None, pts: int) -> list[tuple[int, bytes, bool]]:
        """Packets ``(pts, sample, is_keyframe)`` out for frame ``pts``; ``bgr`` None flushes the encoder.

        ``bgr`` is (H, W, 3) uint8 BGR or (H, W) gray.
        """
        if bgr is None:
            packets = self.ctx.encode(None)
        else:
            img = bgr[:self.height, :self.width]
            cv2.cvtColor(img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), cv2.COLOR_BGR2YUV_I420,
                         dst=self._yuv)
            frame = self._av.VideoFrame.from_ndarray(self._yuv, format="yuv420p")
            frame.pts = pts
            packets = self.ctx.encode(frame)
        return [(int(p.pts), bytes(p), bool(p.is_keyframe)) for p in packets]


def open_video_encoder(options: VideoOptions, width: int, height: int, fps: float) -> tuple[VideoEncoder | None, str | None]:
    """The video encoder ``options`` asks for, or None for JPEG; with the reason when it falls back to JPEG.

    An encoder that cannot be opened (PyAV missing, a build without the
    codec, settings it refuses) means JPEG instead; the caller warns once
    (:func:`warn_fallback`).
    """
    if options.codec == "jpeg":
        return None, None
    try:
        return VideoEncoder(options.codec, width, height, fps, options), None
    except ImportError:
        return None, f"image codec {options.codec}: PyAV is not installed (pip install av)"
    except Exception as exc:  # noqa: BLE001 - PyAV raises FFmpeg errors of many kinds; each means "not here"
        return None, f"image codec {options.codec}: the encoder cannot be opened ({exc})"


def warn_fallback(reason: str | None) -> None:
    """The one warning of a video codec replaced by JPEG (nothing when ``reason`` is None)."""
    if reason is not None:
        warnings.warn(f"rerun log: {reason}; logging JPEG frames instead", stacklevel=3)


def _lower_this_threads_priority(step: int) -> None:
    """Raise the calling thread's nice value by ``step`` (Linux: nice is per thread); threads it starts inherit it."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + step))
    except (AttributeError, OSError):
        pass  # no per-thread priority here: the encoder then competes with the loop as an equal


class FrameEncoder(threading.Thread):
    """Encodes and logs the camera frames and tracker maps off the loop's thread.

    The loop copies each frame into one of ``queue_frames`` preallocated
    buffers and queues it. When every buffer is in use (the encoder is
    behind), :meth:`submit_image` waits at most ``max_wait_frames`` frame
    intervals and then leaves the frame out of the log, counting it in
    ``frames_dropped``: the encoder never holds the loop up for longer, and
    never piles frames up in memory. Maps are left out (``maps_dropped``) while
    the encoder is behind.

    The thread runs ``encoder_nice`` steps below the loop's priority and opens
    the video encoder itself, so the encoder's own threads inherit that: when
    the CPU is short, the simulation goes first and the log drops frames.
    rerun's ``set_time`` is per thread, so this thread keeps its own clock; its
    ``rr.log`` calls still go through the chunk batcher.

    Parameters
    ----------
    rec : rr.RecordingStream
    image_path : str
        Entity of the frames.
    shape : tuple of int
        (H, W, 3) of the frames as logged; a frame of another size given to
        :meth:`submit_image` is shrunk to it (:func:`shrink`).
    fps : float
        Frame rate, Hz.
    options : VideoOptions
        ``codec`` "jpeg", or a video codec that falls back to JPEG when it
        cannot be opened (:attr:`fallback` says why).
    """

    def __init__(self, rec: "rr.RecordingStream", image_path: str, shape: tuple[int, int, int], fps: float,
                 options: VideoOptions) -> None:
        import rerun as rr

        super().__init__(name="rerun-encoder", daemon=True)
        self.rec, self.opts, self.image_path = rec, options, image_path
        self.video: VideoEncoder | None = None
        self.fallback: str | None = None  # why the frames are JPEG although a video codec was asked for
        self._shape, self._fps = shape, fps
        self._opened = threading.Event()
        self.error: BaseException | None = None
        self.cpu_s = 0.0  # this thread's CPU time, s (set when it ends)
        self.frames_logged = 0  # frames whose image (or video sample) was logged
        self.frames_dropped = 0  # frames left out because the encoder was behind
        self.maps_dropped = 0  # tracker-map updates left out likewise
        self._wait_s = options.max_wait_frames / fps
        self._jobs: queue.Queue = queue.Queue()
        self._free: queue.Queue = queue.Queue()
        for _ in range(options.queue_frames):
            self._free.put(np.empty(shape, np.uint8))
        self._pts_time: dict[int, float] = {}
        self.start()
        self._opened.wait()
        if self.video is not None:
            rec.log(image_path, rr.VideoStream(codec=self.video.rerun_codec), static=True)

    @property
    def codec(self) -> str:
        """The codec in use: ``av1``, ``h264`` or ``jpeg``."""
        return self.video.codec if self.video is not None else "jpeg"

    def submit_image(self, k: int, t: float, bgr: np.ndarray) -> bool:
        """Queue frame ``k`` (copied, shrunk to the logged size); False when left out because the encoder is behind."""
        try:
            buf = self._free.get(timeout=self._wait_s) if math.isfinite(self._wait_s) else self._free.get()
        except queue.Empty:
            self.frames_dropped += 1
            return False
        shrink(bgr, (self._shape[1], self._shape[0]), dst=buf)
        self._jobs.put(("image", k, t, buf))
        return True

    def submit_maps(self, k: int, t: float, maps: list[tuple[str, np.ndarray]]) -> None:
        """Queue the tracker maps ``[(path, (h, w) array)]`` of frame ``k`` (copied), unless the encoder is behind."""
        if self._free.qsize() == 0 and math.isfinite(self._wait_s):
            self.maps_dropped += 1
            return
        self._jobs.put(("maps", k, t, [(path, np.array(m, np.float32)) for path, m in maps]))

    def drain(self) -> None:
        """Wait until every queued frame and map is logged."""
        self._jobs.join()

    def finish(self) -> None:
        """Encode what is queued, flush the video encoder and end the thread."""
        self._jobs.put(None)
        self.join()

    def run(self) -> None:
        try:
            _lower_this_threads_priority(self.opts.encoder_nice)
            h, w = self._shape[:2]
            self.video, self.fallback = open_video_encoder(self.opts, w, h, self._fps)
        finally:
            self._opened.set()
        while (job := self._jobs.get()) is not None:
            kind, k, t, payload = job
            try:
                if self.error is None:
                    self._image(k, t, payload) if kind == "image" else self._maps(k, t, payload)
            except BaseException as exc:  # reported to the loop thread at its next frame
                self.error = exc
            finally:
                if kind == "image":
                    self._free.put(payload)
                self._jobs.task_done()
        try:
            if self.video is not None and self.error is None:
                self._send_packets(self.video.encode(None, 0))
        except BaseException as exc:
            self.error = exc
        self._jobs.task_done()
        self.cpu_s = time.thread_time()

    def _at(self, k: int, t: float) -> None:
        # set_time is per thread: this sets the encoder thread's clock only
        self.rec.set_time("frame", sequence=k)
        self.rec.set_time("sim_time", duration=t)

    def _image(self, k: int, t: float, bgr: np.ndarray) -> None:
        import rerun as rr

        if self.video is None:
            self._at(k, t)
            self.rec.log(self.image_path, rr.EncodedImage(contents=jpeg_bytes(bgr, self.opts.jpeg_quality, optimize=True),
                                                          media_type="image/jpeg"))
            self.frames_logged += 1
            return
        self._pts_time[k] = t
        self._send_packets(self.video.encode(bgr, k))

    def _send_packets(self, packets: list[tuple[int, bytes, bool]]) -> None:
        import rerun as rr

        for pts, data, key in packets:
            self._at(pts, self._pts_time.pop(pts))
            self.rec.log(self.image_path, rr.VideoStream.from_fields(sample=data, is_keyframe=key))
            self.frames_logged += 1

    def _maps(self, k: int, t: float, maps: list[tuple[str, np.ndarray]]) -> None:
        self._at(k, t)
        for path, m in maps:
            self.rec.log(path, map_image(m))
