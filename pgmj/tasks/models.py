"""Where the MJCF files are: `model_path`, for the domains and the checks (no dm_control, no MuJoCo)."""

import importlib.resources
import pathlib


def model_path(filename: str) -> pathlib.Path:
    """Path of an MJCF file shipped in ``models/`` (editable install or wheel)."""
    path = importlib.resources.files("pgmj") / "models" / filename
    if not path.is_file():
        raise FileNotFoundError(f"model file {filename!r} is missing from the pgmj installation ({path})")
    return pathlib.Path(str(path))
