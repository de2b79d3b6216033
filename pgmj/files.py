"""Run files: atomic writes (temp file, then rename) and checkpoints loaded with weights_only.

Nothing is half-written: every file goes to ``NAME.tmp``, is flushed to disk and
renamed over ``NAME``. Checkpoints are loaded with ``torch.load(weights_only=True)``
only, and a missing, truncated, corrupt or foreign file gives one sentence.
"""

import importlib.metadata
import io
import os
from pathlib import Path

import numpy as np
import torch


def atomic_write_bytes(path: Path, data: bytes):
    tmp = Path(f"{path}.tmp")
    with open(tmp, "wb") as file:
        file.write(data)
        file.flush()
        os.fsync(file.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str):
    atomic_write_bytes(path, text.encode())


def atomic_torch_save(obj, path: Path):
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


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
    """The versions of pgmj and of what it runs on, for config.json and the study's report."""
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
            "shimmy": installed("shimmy"), "numpy": np.__version__}
