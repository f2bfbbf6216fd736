"""Write frames to an MP4 file with PyAV (bundled FFmpeg; no system libraries needed)."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np


def write_mp4(frames: list[np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """H.264 (yuv420p) when the bundled FFmpeg has an encoder for it, else MPEG-4 Part 2."""
    if not frames:
        raise ValueError("frames: expected at least one (H, W, 3) uint8 frame, got none")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames[0].shape[:2]
    width, height = width - width % 2, height - height % 2  # yuv420p needs even sizes
    with av.open(str(path), mode="w") as container:
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        stream = container.add_stream(codec, rate=int(round(fps)))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for frame in frames:
            image = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame[:height, :width]), format="rgb24")
            for packet in stream.encode(image):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path
