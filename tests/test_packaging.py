"""The MJCF files are found from the editable install and from a wheel installed in a fresh venv."""

import pathlib
import shutil
import subprocess
import sys

import pytest

import pgmj
from pgmj.tasks import model_path

REPO = pathlib.Path(__file__).resolve().parents[1]
PROBE = ("import pgmj, pathlib; from pgmj.tasks import model_path, load; "
         "print(pathlib.Path(pgmj.__file__).resolve()); print(model_path('cartpole.xml').resolve()); "
         "load('cartpole', 'balance').reset()")


def test_models_found_from_this_install():
    assert model_path("cartpole.xml").is_file()
    with pytest.raises(FileNotFoundError, match="missing"):
        model_path("no_such_model.xml")


def test_models_found_from_a_wheel_in_a_fresh_venv(tmp_path):
    source = tmp_path / "src"
    shutil.copytree(REPO, source, symlinks=True,
                    ignore=shutil.ignore_patterns(".git", "build", "dist", "runs", "reports", "*.egg-info",
                                                  "__pycache__", "videos", ".pytest_cache", ".hypothesis"))
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(wheels), str(source)], check=True, capture_output=True)
    wheel = next(wheels.glob("pgmj-*.whl"))
    venv = tmp_path / "venv"
    # System site packages provide mujoco, torch & co.; the wheel's pgmj must shadow the editable one.
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([python, "-m", "pip", "install", "--no-deps", "-q", str(wheel)], check=True,
                   capture_output=True)
    out = subprocess.run([python, "-c", PROBE], cwd=tmp_path, check=True, capture_output=True, text=True)
    package, model = (pathlib.Path(line) for line in out.stdout.split())
    assert venv in package.parents, f"imported {package}, not the wheel's copy"
    assert venv in model.parents and model.is_file()
    assert REPO not in model.parents
