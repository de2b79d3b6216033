"""Run files: atomic writes (temp file, then rename), a run folder's lock, checkpoints loaded with weights_only.

Nothing is half-written: every file goes to a temp file of a unique name in
the same folder, is flushed to disk, renamed over ``NAME``, and the folder is
fsynced so that the rename itself survives a crash. Checkpoints are loaded
with ``torch.load(weights_only=True)`` only, and a missing, truncated, corrupt
or foreign file gives one sentence. `RunLock` keeps a second process from
writing a run folder that another is writing.
"""

import fcntl
import glob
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


def _temp_prefix(path: Path) -> str:
    return f".{path.name}."


TEMP_SUFFIX = ".tmp"


def naming_the_target(error: OSError, path: Path) -> OSError:
    """`error` (of its own type: PermissionError, ...) with `path` as its file name: a failed write() or
    fsync() names no file, and a failed mkstemp names the temp file, where the user needs the target."""
    if error.errno is None:
        return error
    renamed = type(error)(error.errno, error.strerror or os.strerror(error.errno), str(path))
    renamed.__traceback__ = error.__traceback__
    return renamed


def atomic_write_bytes(path: Path, data: bytes):
    """Writes `data` to a unique temp file beside `path`, fsyncs it, renames it over `path`, fsyncs the folder.

    On any failure (a full disk, no permission, `path` a folder, Ctrl-C) the old file stays as it was and the
    temp file is removed; an OSError names `path`."""
    path = Path(path)
    tmp = None
    try:
        descriptor, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path), suffix=TEMP_SUFFIX)
        os.fchmod(descriptor, 0o666 & ~_umask())  # mkstemp makes 0600; the file gets the usual mode
        with os.fdopen(descriptor, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, path)
    except BaseException as error:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise naming_the_target(error, path) from None
        raise
    _fsync_folder(path.parent)


def remove_stale_temp_files(folder: Path, names) -> list[Path]:
    """Removes the temp files that a killed writer of `names` left in `folder` (call it holding the folder's lock,
    when nobody else writes there); returns what it removed."""
    stale = [p for name in names for p in Path(folder).glob(f"{glob.escape(_temp_prefix(Path(name)))}*{TEMP_SUFFIX}")]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def atomic_write_text(path: Path, text: str):
    atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj, path: Path):
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def atomic_save_figure(figure, path: Path, **savefig_kwargs) -> Path:
    """A matplotlib figure rendered in memory (in the format of `path`'s suffix), then written atomically."""
    path = Path(path)
    buffer = io.BytesIO()
    figure.savefig(buffer, format=path.suffix.lstrip(".") or "png", **savefig_kwargs)
    atomic_write_bytes(path, buffer.getvalue())
    return path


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
        folder = self.path.parent
        if folder.exists() and not folder.is_dir():
            raise FileExistsError(f"{folder} is a file, not a run folder; choose another output folder")
        folder.mkdir(parents=True, exist_ok=True)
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


def load_torch_file(path):
    """torch.load(weights_only=True) with one clear sentence for a missing, truncated or corrupt file."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a pgmj file; move it away or choose another path")
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        data = path.read_bytes()
    except OSError as error:  # no permission to read it, an I/O error: the file itself may be fine
        raise naming_the_target(error, path) from None
    try:
        obj = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for bad files
        raise ValueError(f"{path} is corrupt or truncated and cannot be loaded ({type(error).__name__})") from None
    return obj


def load_pgmj_file(path, expected_format: str) -> dict:
    """`load_torch_file`, and one clear sentence for a foreign file (not a dict of the expected ``format``)."""
    path = Path(path)
    obj = load_torch_file(path)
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
