"""A short GIF cut from a study video: small enough to commit beside the report, and shown inline on any page."""

from pathlib import Path

import numpy as np


def short_gif(video: Path, gif: Path, seconds: float = 3.0, fps: float = 10.0, width: int = 320) -> Path:
    """The first `seconds` of `video` at `fps` frames per second, `width` pixels wide (every n-th pixel),
    written to `gif` through a temporary file. Returns `gif`."""
    import imageio.v2 as imageio

    import imageio.v3 as iio

    from pgmj.training.files import atomic_write_bytes

    reader = imageio.get_reader(str(video))
    try:
        source_fps = float(reader.get_meta_data().get("fps", fps))
        every = max(1, round(source_fps / fps))
        frames = []
        for index, frame in enumerate(reader):
            if index >= seconds * source_fps:
                break
            if index % every == 0:
                stride = max(1, frame.shape[1] // width)
                frames.append(np.ascontiguousarray(frame[::stride, ::stride]))
    finally:
        reader.close()
    if not frames:
        raise ValueError(f"{video} has no frames to cut a GIF from")
    data = iio.imwrite("<bytes>", np.stack(frames), extension=".gif", duration=1000 * every / source_fps, loop=0)
    atomic_write_bytes(Path(gif), data)
    return Path(gif)
