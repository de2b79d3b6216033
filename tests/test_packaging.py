"""The MJCF files are found from the editable install and from a wheel installed in a fresh venv.

The fresh venv sees this interpreter's packages (mujoco, torch & co.) through a
``.pth`` line naming its site-packages, which works whether the tests run in a
venv or in a base interpreter (``--system-site-packages`` would give a venv's
*base* interpreter instead). A ``.pth`` line adds a folder, not the ``.pth``
files in it, so the editable install's finder stays out and the wheel's pgmj
is the one imported.
"""

import pathlib
import shutil
import subprocess
import sys
import sysconfig

import pytest

from pgmj.tasks import model_path

REPO = pathlib.Path(__file__).resolve().parents[1]
PROBE = ("import pgmj, pathlib; from pgmj.tasks import model_path, load; "
         "print(pathlib.Path(pgmj.__file__).resolve()); print(model_path('cartpole.xml').resolve()); "
         "load('cartpole', 'balance').reset()")


def _run(command, **kwargs):
    """subprocess.run that fails with the child's stdout and stderr in the message."""
    result = subprocess.run([str(part) for part in command], capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        pytest.fail(f"{' '.join(map(str, command))} exited {result.returncode}\n"
                    f"--- stdout\n{result.stdout}\n--- stderr\n{result.stderr}")
    return result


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
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", wheels, source])
    wheel = next(wheels.glob("pgmj-*.whl"))
    import zipfile

    assert "pgmj/py.typed" in zipfile.ZipFile(wheel).namelist()  # PEP 561: type checkers read pgmj's hints
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv])
    python = venv / "bin" / "python"
    child_site = pathlib.Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
                              .stdout.strip())
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (child_site / "parent_packages.pth").write_text("\n".join(sorted(ours)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "-q", wheel])
    out = _run([python, "-c", PROBE], cwd=tmp_path)
    package, model = (pathlib.Path(line) for line in out.stdout.split())
    assert venv in package.parents, f"imported {package}, not the wheel's copy"
    assert venv in model.parents and model.is_file()
    assert REPO not in model.parents
