"""The camera frames of a log decoded back to BGR: the reader of what :mod:`sim.rerun.video` encodes.

Video samples (AV1 or H.264, ``VideoStream``) decode through PyAV, JPEG
frames (``EncodedImage``) through OpenCV. rerun and PyAV load only when a log
is read.
"""

from __future__ import annotations

import warnings

import cv2
import numpy as np

from sim.rerun import paths


def read_logged_frames(rrd_path, entity: str = paths.IMAGE, wanted=None) -> dict[int, np.ndarray]:
    """Decode the frames a log holds under ``entity`` back to BGR (PyAV for video, OpenCV for JPEG).

    Parameters
    ----------
    rrd_path : path-like
    entity : str
        The image entity (the closed loop's camera image by default).
    wanted : collection of int, optional
        Frame indices to return (video is still decoded from the start);
        all when None.

    Returns
    -------
    dict
        frame index -> (H, W, 3) uint8 BGR, in frame order.
    """
    import rerun.chunk as rrc

    entity = "/" + entity.lstrip("/")
    codec, samples, jpegs = None, [], []
    with warnings.catch_warnings():  # a log cut short has no footer: rerun says so, and streams it all the same
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        reader = rrc.RrdReader(str(rrd_path))
    for chunk in reader.stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "VideoStream:codec" in names:
            codec = batch.column("VideoStream:codec").to_pylist()[0][0]
        if "VideoStream:sample" in names:
            blobs = batch.column("VideoStream:sample").flatten()
            samples += [(k, blobs[i].values.to_numpy().tobytes())
                        for i, k in enumerate(batch.column("frame").to_pylist())]
        if "EncodedImage:blob" in names:
            blobs = batch.column("EncodedImage:blob").flatten()
            jpegs += [(k, blobs[i]) for i, k in enumerate(batch.column("frame").to_pylist())]
    keep = (lambda k: True) if wanted is None else set(wanted).__contains__
    out: dict[int, np.ndarray] = {}
    if jpegs:
        for k, blob in sorted(jpegs, key=lambda kb: kb[0]):
            if keep(k):
                out[k] = cv2.imdecode(blob.values.to_numpy(), cv2.IMREAD_COLOR)
        return out
    if not samples:
        return out
    import av
    import rerun as rr

    decoder = av.CodecContext.create("libdav1d" if codec == rr.VideoCodec.AV1.value else "h264", "r")
    decoded = []
    for k, data in sorted(samples, key=lambda ks: ks[0]):
        packet = av.Packet(data)
        packet.pts = k  # the frame index travels with the sample through the decoder
        decoded += decoder.decode(packet)
    decoded += decoder.decode(None)
    for frame in decoded:
        if keep(frame.pts):
            out[int(frame.pts)] = frame.to_ndarray(format="bgr24")
    return dict(sorted(out.items()))
