"""constraints.txt is one consistent set: every pinned package's requirements on another pinned package hold at
the pinned versions (moviepy 2.2.1 requires pillow < 12, so pillow 13 broke `pgmj[video]`), the extras' ranges
in pyproject.toml admit the pins, and the README's CI command installs the video extra so that RecordVideo's
test runs."""

import importlib.metadata
import pathlib
import re
import tomllib

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = pathlib.Path(__file__).resolve().parents[1]


def _pins() -> dict:
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        match = re.match(r"([^#=\s]+)==(\S+)", line)
        if match:
            pins[canonicalize_name(match.group(1))] = match.group(2)
    return pins


def _extras() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]


def test_every_installed_pins_requirements_on_other_pins_hold_at_the_pinned_versions():
    pins = _pins()
    checked, broken = 0, []
    for distribution in importlib.metadata.distributions():
        name = canonicalize_name(distribution.metadata["Name"])
        if pins.get(name) != distribution.version:  # its metadata speaks for the pinned version only
            continue
        for text in distribution.requires or []:
            requirement = Requirement(text)
            if requirement.marker is not None and not requirement.marker.evaluate({"extra": ""}):
                continue
            pinned = pins.get(canonicalize_name(requirement.name))
            if pinned is None:
                continue
            checked += 1
            if not requirement.specifier.contains(pinned, prereleases=True):
                broken.append(f"{name} {distribution.version} needs {text}, constraints.txt pins {pinned}")
    print(f"{checked} requirements between pinned packages checked")
    assert checked > 20
    assert not broken, "; ".join(broken)


def test_the_video_extra_admits_the_pinned_moviepy_2():
    pins = _pins()
    (moviepy,) = [Requirement(text) for text in _extras()["video"] if Requirement(text).name == "moviepy"]
    assert pins["moviepy"].split(".")[0] == "2", "moviepy 1.0.3's writer adds a frame to RecordVideo's videos"
    assert moviepy.specifier.contains(pins["moviepy"])
    assert not moviepy.specifier.contains("1.0.3")


def test_the_ci_command_installs_the_video_extra():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"^## Quick start\n.*?^```bash\n(.*?)^```", text, re.S | re.M).group(1)
    command = [line for line in block.splitlines() if line.strip()][1]
    extras = re.search(r'-e "\.\[([^\]]*)\]"', command).group(1).split(",")
    assert "video" in extras and "test" in extras, command


@pytest.mark.skipif(canonicalize_name("moviepy") not in {canonicalize_name(d.metadata["Name"])
                                                          for d in importlib.metadata.distributions()},
                    reason="moviepy is not installed (pip install -c constraints.txt -e '.[video]')")
def test_installed_moviepy_is_the_pinned_one():
    assert importlib.metadata.version("moviepy") == _pins()["moviepy"]
