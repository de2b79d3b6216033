"""A short GIF cut from a study video: small enough to commit beside the report, and shown inline on any page."""

from pathlib import Path

import numpy as np


def short_gif(video: Path, gif: Path, seconds: float = 3.0, fps: float = 10.0, width: int = 320) -> Path:
    """The first `seconds` of `video` at about `fps` frames per second (every n-th frame, so it keeps real
    time), `width` pixels wide (every n-th pixel), written by `pgmj.video.AtomicVideoWriter`. Returns `gif`."""
    import imageio.v2 as imageio

    from pgmj.video import AtomicVideoWriter

    reader = imageio.get_reader(str(video))
    try:
        source_fps = float(reader.get_meta_data().get("fps", fps))
        every = max(1, round(source_fps / fps))
        with AtomicVideoWriter(gif, fps=source_fps / every) as writer:
            for index, frame in enumerate(reader):
                if index >= seconds * source_fps:
                    break
                if index % every == 0:
                    stride = max(1, frame.shape[1] // width)
                    writer.append(np.ascontiguousarray(frame[::stride, ::stride]))
    finally:
        reader.close()
    if writer.frames == 0:
        Path(gif).unlink(missing_ok=True)
        raise ValueError(f"{video} has no frames to cut a GIF from")
    return Path(gif)
