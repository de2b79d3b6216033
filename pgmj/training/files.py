"""Run files: atomic writes (temp file, then rename), a run folder's lock, checkpoints loaded with weights_only.

Nothing is half-written: every file goes to a temp file of a unique name in
the same folder, is flushed to disk, renamed over ``NAME``, and the folder is
fsynced so that the rename itself survives a crash. Checkpoints are loaded
with ``torch.load(weights_only=True)`` only, and a missing, truncated, corrupt
or foreign file gives one sentence. `RunLock` keeps a second process from
writing a run folder that another is writing.
"""

import fcntl
import importlib.metadata
import io
import os
import tempfile
from pathlib import Path

import numpy as np
import torch


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_folder(folder: Path):
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


TEMP_SUFFIX = ".tmp"  # an atomic write's temp file: ".NAME.<random>.tmp" beside NAME


def is_temp_file(path: Path) -> bool:
    """A temp file of `atomic_write_bytes`: one that a process killed mid-write leaves behind, never a result."""
    return path.name.startswith(".") and path.name.endswith(TEMP_SUFFIX)


def atomic_write_bytes(path: Path, data: bytes):
    """Writes `data` to a unique temp file beside `path`, fsyncs it, renames it over `path`, fsyncs the folder."""
    path = Path(path)
    descriptor, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        os.fchmod(descriptor, 0o666 & ~_umask())  # mkstemp makes 0600; the file gets the usual mode
        with os.fdopen(descriptor, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


def atomic_write_text(path: Path, text: str):
    atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj, path: Path):
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


class RunLock:
    """An exclusive lock on a run folder (``DIR/.lock``, flock: released when the process dies).

        with RunLock(out):
            ...  # write the run

    Raises FileExistsError, one sentence, when another process holds it.
    """

    def __init__(self, folder):
        self.path = Path(folder) / ".lock"
        self._file = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        file = open(self.path, "a+")
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            file.seek(0)
            holder = file.read().strip() or "unknown"
            file.close()
            raise FileExistsError(f"{self.path.parent} is being written by another process (pid {holder}); "
                                  "wait for it to finish or choose another --out") from None
        file.seek(0)
        file.truncate()
        file.write(str(os.getpid()))
        file.flush()
        self._file = file
        return self

    def __exit__(self, *exc):
        if self._file is not None:
            self._file.close()  # closing releases the flock; the file stays, empty of meaning
            self._file = None


def load_pgmj_file(path, expected_format: str) -> dict:
    """torch.load(weights_only=True) with one clear sentence for a missing, truncated or foreign file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for bad files
        raise ValueError(f"{path} is corrupt or truncated and cannot be loaded ({type(error).__name__})") from None
    if not isinstance(obj, dict) or obj.get("format") not in expected_format.split("|"):
        raise ValueError(f"{path} is not a pgmj {expected_format.replace('pgmj-', '')} file")
    return obj


def versions() -> dict:
    """The versions of pgmj and of what its figures depend on (scipy: the LQR, the tests and CIs), for config.json
    and the study's report."""
    import gymnasium
    import mujoco

    import pgmj

    def installed(distribution):
        try:
            return importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    return {"pgmj": pgmj.__version__, "torch": torch.__version__, "mujoco": mujoco.__version__,
            "dm_control": installed("dm-control"), "gymnasium": gymnasium.__version__,
            "shimmy": installed("shimmy"), "numpy": np.__version__, "scipy": installed("scipy")}
