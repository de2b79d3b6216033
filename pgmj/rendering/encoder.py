"""Video files written atomically: MP4 (H.264) through ffmpeg, or GIF through Pillow.

Frames go to ``.NAME.partial-PID.EXT`` beside the final file. `AtomicVideoWriter.close` renames it
into place only once the file is known whole:

| format | whole when                                                                              |
|--------|-----------------------------------------------------------------------------------------|
| MP4    | ffmpeg exits with status 0, and decoding the file gives back every frame appended       |
| GIF    | written whole (Pillow makes it in memory), and it decodes to its end, lasting as long as its frames |

Anything else (a full disk, no permission, ffmpeg's failure, Ctrl-C; SIGTERM under ``pgmj video``)
removes the temporary file and leaves the old file, if any, as it was. A failure is an OSError naming
the final path (errno ENOSPC when ffmpeg ran out of space), so that `pgmj.cli` says it in one sentence.
"""

import errno
import io
import math
import os
import subprocess
import tempfile
from fractions import Fraction
from pathlib import Path

import numpy as np

GIF_DURATION_STEP_MS = 10  # a GIF stores each frame's duration in hundredths of a second


class AtomicVideoWriter:
    """Streams frames to MP4 (H.264, the ffmpeg of imageio-ffmpeg) or GIF, chosen by the file's extension.

        with AtomicVideoWriter("videos/run.mp4", fps=50) as writer:
            writer.append(frame)  # (H, W, 3) uint8
    """

    def __init__(self, path, fps: float, quality: float = 8.0):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in (".mp4", ".gif"):
            raise ValueError(f"the output must end in .mp4 or .gif, got {str(path)!r}")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        if self.path.is_dir():
            raise ValueError(f"{self.path} is a folder; give the video a file name ending in {suffix}")
        if not self.path.parent.is_dir():
            raise FileNotFoundError(f"the output folder {str(self.path.parent)!r} does not exist")
        self.temporary = self.path.with_name(f".{self.path.stem}.partial-{os.getpid()}{self.path.suffix}")
        self.fps, self.quality, self.frames = float(fps), quality, 0
        self._process = self._gif = self._log = None
        try:  # made here, so that no permission or a read-only disk is an OSError naming the video
            self.temporary.touch()
        except OSError as error:
            raise self._naming_path(error) from None
        if suffix == ".gif":  # made in memory (Pillow writes a GIF at the end), then written to the file here
            import imageio.v2 as imageio

            self._gif_bytes = io.BytesIO()
            self._gif = imageio.get_writer(self._gif_bytes, format="GIF", mode="I", duration=1000.0 / self.fps,
                                           loop=0)

    def _naming_path(self, error: OSError) -> OSError:
        return type(error)(error.errno, error.strerror or os.strerror(error.errno), str(self.path))

    def _start_ffmpeg(self, height: int, width: int):
        import imageio_ffmpeg

        crf = int((1 - self.quality / 10.0) * 51)  # imageio's scale: quality 0-10 is x264's crf 51-0
        command = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-f", "rawvideo", "-vcodec", "rawvideo",
                   "-s", f"{width}x{height}", "-pix_fmt", "rgb24", "-r", str(Fraction(self.fps).limit_denominator()),
                   "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", str(crf),
                   "-v", "error", str(self.temporary)]
        self._log = tempfile.TemporaryFile()  # ffmpeg's messages; a file, so that a full pipe never stalls it
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log)

    def append(self, frame: np.ndarray):
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if self._gif is not None:
            self._gif.append_data(frame)
        else:
            if frame.ndim != 3 or frame.shape[2] != 3 or frame.shape[0] % 2 or frame.shape[1] % 2:
                raise ValueError(f"an MP4 frame is (H, W, 3) with H and W even, got {frame.shape}")
            if self._process is None:
                self._start_ffmpeg(*frame.shape[:2])
                self._shape = frame.shape
            elif frame.shape != self._shape:
                raise ValueError(f"every frame of a video has one size: {self._shape}, then {frame.shape}")
            if self._process.stdin is not None:
                try:
                    self._process.stdin.write(frame.tobytes())
                except BrokenPipeError:  # ffmpeg has stopped: its exit status says why, else the frames counted
                    self._process.stdin = None
                    status = self._process.wait()
                    if status != 0:
                        self._ffmpeg_failed(status)
        self.frames += 1

    def _ffmpeg_failed(self, status: int):
        self._log.seek(0)
        lines = [line for line in self._log.read().decode(errors="replace").splitlines() if line.strip()]
        said = lines[-1].strip() if lines else "no message"
        if any("No space left" in line for line in lines):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
        raise OSError(errno.EIO, f"ffmpeg failed writing it (exit status {status}: {said})", str(self.path))

    def _check_whole(self):
        """The temporary file is the whole video: ffmpeg's exit status, then the frames decoded back."""
        if self._gif is not None:
            gif, self._gif = self._gif, None
            gif.close()
            with open(self.temporary, "wb") as file:
                file.write(self._gif_bytes.getvalue())
                file.flush()
                os.fsync(file.fileno())
            decoded, milliseconds = gif_frames_and_duration(self.temporary)
            expected = self.frames * 1000.0 / self.fps
            # Pillow merges identical consecutive frames into one that lasts as long; each stored duration
            # is rounded to hundredths of a second.
            if decoded < 1 or abs(milliseconds - expected) > GIF_DURATION_STEP_MS * self.frames:
                raise OSError(errno.EIO, f"the GIF written decodes to {decoded} frames of {milliseconds:.0f} ms, "
                                         f"not {self.frames} frames of {expected:.0f} ms", str(self.path))
            return
        if self._process is None:
            raise ValueError(f"no frames were given for {self.path}")
        if self._process.stdin is not None:
            self._process.stdin.close()
            self._process.stdin = None
        status = self._process.wait()
        if status != 0:
            self._ffmpeg_failed(status)
        import imageio_ffmpeg

        try:
            decoded, _ = imageio_ffmpeg.count_frames_and_secs(str(self.temporary))
        except RuntimeError:  # ffmpeg cannot read the file at all
            decoded = 0
        if decoded != self.frames:
            raise OSError(errno.EIO, f"the MP4 written decodes to {decoded} of its {self.frames} frames",
                          str(self.path))

    def close(self):
        """Renames the temporary file over `path` once it is known whole; else removes it and raises."""
        try:
            self._check_whole()
            os.replace(self.temporary, self.path)
        except BaseException as error:
            self.abort()
            if isinstance(error, OSError) and error.errno is not None and error.filename != str(self.path):
                raise self._naming_path(error) from None
            raise
        if self._log is not None:
            self._log.close()
            self._log = None
        descriptor = os.open(self.path.parent, os.O_RDONLY)  # the rename itself survives a crash
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)

    def abort(self):
        """Stops the encoder and removes the temporary file; the file at `path` stays as it was."""
        try:
            if self._gif is not None:
                gif, self._gif = self._gif, None
                try:
                    gif.close()
                except Exception:  # noqa: BLE001  (the partial file is removed below either way)
                    pass
            if self._process is not None and self._process.poll() is None:
                self._process.kill()
                self._process.wait()
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None
            self.temporary.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_value, traceback):
        if exc_type is None:
            self.close()
        else:
            self.abort()  # an exception or Ctrl-C; SIGTERM too under ``pgmj video`` (`SIGTERM_INTERRUPTS`)


def gif_frames_and_duration(path) -> tuple[int, float]:
    """(frames, total milliseconds) of a GIF, decoded to its end; (0, 0) for a file that is not a whole GIF."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            frames, milliseconds = 0, 0.0
            while True:
                image.load()
                frames += 1
                milliseconds += image.info.get("duration", 0)
                try:
                    image.seek(image.tell() + 1)
                except EOFError:
                    return frames, milliseconds
    except (OSError, ValueError, SyntaxError):  # Pillow's errors for a cut or foreign file
        return 0, 0.0
