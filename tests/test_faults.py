"""Fault injection: every probe of issue 24, each asserting one sentence, a non-zero exit, and what is left on disk.

The probes: operating-system faults (no permission, a full disk, a folder where a file belongs), run files
that are not the run's (foreign, truncated, ill-typed, hand-edited), two processes on one fresh folder,
videos written over good ones, SIGKILL and SIGTERM at seeded random points, and a seeded fuzz of the run
files. A full disk is a real tmpfs where one can be mounted (root), and a fake one (a write that fails
with ENOSPC, ffmpeg writing to /dev/full) everywhere; no permission is a folder of mode 555 for a process
without CAP_DAC_OVERRIDE.
"""

import contextlib
import ctypes
import errno
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from pgmj import cli
from pgmj.training import files
from pgmj.training.config import TrainConfig, load_config
from pgmj.training.loop import train
from pgmj.training.run_files import read_metrics

REPO = Path(__file__).resolve().parents[1]
TINY = dict(task="cartpole/balance_v0", agent="ppo", episodes=4, checkpoint_every=2, criterion="none")
TINY_FLAGS = ["--task", "cartpole/balance_v0", "--agent", "ppo", "--episodes", "4", "--checkpoint-every", "2",
              "--criterion", "none", "--no-progress"]


def pgmj(capsys, *args) -> tuple[int, list[str]]:
    """`pgmj ARGS` in this process: (exit status, the lines it wrote to stderr)."""
    capsys.readouterr()
    status = cli.main([str(a) for a in args])
    return status, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def one_sentence(lines, *fragments):
    """The command said exactly one line, with every fragment in it, and no traceback."""
    assert len(lines) == 1, lines
    assert "Traceback" not in lines[0] and all(f in lines[0] for f in fragments), (lines[0], fragments)
    return lines[0]


def snapshot(folder) -> dict:
    """{name: bytes} of every file under `folder` (the lock file aside, whose content is its holder's pid)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(Path(folder).rglob("*"))
            if p.is_file() and p.name != ".lock"}


def leftovers(folder) -> list[str]:
    """Temp and partial files: what a writer that did not finish would leave."""
    return sorted(p.name for p in Path(folder).rglob("*") if p.name.endswith(".tmp") or ".partial" in p.name)


def metrics_without_wall_time(folder):
    text = (Path(folder) / "metrics.csv").read_text().splitlines()
    header = text[0].split(",")
    keep = [i for i, name in enumerate(header) if name != "wall_time"]
    return [[line.split(",")[i] for i in keep] for line in text]


@pytest.fixture(scope="module")
def finished_runs(tmp_path_factory):
    """A finished tiny run of each engine, to be copied by the tests that damage one."""
    root = tmp_path_factory.mktemp("runs")
    for engine in ("sequential", "lockstep"):
        train(TrainConfig(**TINY, engine=engine), root / engine, progress=False)
    return root


def copy_run(finished_runs, tmp_path, engine="lockstep", name="run") -> Path:
    folder = tmp_path / name
    shutil.copytree(finished_runs / engine, folder)
    return folder


def resave(folder, **changes):
    """checkpoint.pt with `changes` (None removes an entry), saved as torch would; unfinished unless told."""
    state = torch.load(folder / "checkpoint.pt", weights_only=True)
    state.update({"finished": False, **{k: v for k, v in changes.items() if v is not None}})
    for key in [k for k, v in changes.items() if v is None]:
        state.pop(key)
    torch.save(state, folder / "checkpoint.pt")
    return state


# ---------------------------------------------------------------------------------------------------------------------
# Operating-system faults: no permission, a full disk, a folder where a file belongs
# ---------------------------------------------------------------------------------------------------------------------

CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, PR_CAPBSET_DROP = 1, 2, 24


def _without_dac_override():
    """preexec_fn: this child, root or not, is held to the files' modes (chmod does not bind root otherwise)."""
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH):
        if libc.prctl(PR_CAPBSET_DROP, capability, 0, 0, 0) != 0 and os.geteuid() == 0:
            os._exit(77)


def run_held_to_modes(script: str) -> subprocess.CompletedProcess:
    """`script` in a Python child without CAP_DAC_OVERRIDE; skips the test where the capability cannot be dropped."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], cwd=REPO, capture_output=True, text=True,
                            preexec_fn=_without_dac_override, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONDONTWRITEBYTECODE": "1"})
    if result.returncode == 77:
        pytest.skip("cannot drop CAP_DAC_OVERRIDE here")
    return result


def test_an_unwritable_out_is_one_sentence_for_train_compare_and_video_and_writes_nothing(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    result = run_held_to_modes(f"""
        import contextlib, io, json, os
        from pgmj import cli
        locked = {str(locked)!r}
        if os.access(locked, os.W_OK):
            raise SystemExit(77)
        said = {{}}
        for name, argv in {{
                "train": ["train", "--episodes", "2", "--no-progress", "--out", locked + "/run"],
                "compare": ["compare", "--agents", "ppo", "--seeds", "1", "--episodes", "2", "--workers", "1",
                            "--out", locked + "/cmp"],
                "video": ["video", "--task", "cartpole/balance", "--max-steps", "5", "--width", "64", "--height", "48",
                          "--out", locked + "/v.mp4"]}}.items():
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                status = cli.main(argv)
            said[name] = [status, [line for line in err.getvalue().splitlines() if line.strip() and "frame" not in line]]
        print(json.dumps(said))
    """)
    locked.chmod(0o755)
    assert result.returncode == 0, result.stderr
    said = json.loads(result.stdout.strip().splitlines()[-1])
    for name, path in (("train", "run"), ("compare", "cmp"), ("video", "v.mp4")):
        status, lines = said[name]
        assert status == 2, (name, lines)
        one_sentence(lines, f"{locked / path}", "permission denied", "give a path you may write to")
    assert list(locked.iterdir()) == []


class FullDisk:
    """A fake file system layer: every atomic write of a pgmj file after the first `allowed` fails with ENOSPC,
    as write() does on a full disk (the temp file is created, its data never fits)."""

    def __init__(self, monkeypatch, allowed: int):
        self.allowed, self.failed = allowed, []
        real_fdopen = os.fdopen
        disk = self

        class FullFile:
            def __init__(self, file):
                self.file = file

            def write(self, data):
                if disk.allowed <= 0:
                    disk.failed.append(self.file.name)
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                disk.allowed -= 1
                return self.file.write(data)

            def __getattr__(self, name):
                return getattr(self.file, name)

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self.file.close()

        monkeypatch.setattr(files.os, "fdopen", lambda fd, mode="r", *a, **k: FullFile(real_fdopen(fd, mode, *a, **k)))


@pytest.mark.parametrize("engine", ["sequential", "lockstep"])
def test_a_full_disk_mid_run_is_one_sentence_and_the_kept_checkpoint_resumes_exactly(tmp_path, capsys, monkeypatch,
                                                                                     engine):
    flags = [*TINY_FLAGS, "--episodes", "6"] + (["--sequential"] if engine == "sequential" else [])
    straight = tmp_path / "straight"
    assert pgmj(capsys, "train", *flags, "--out", straight)[0] == 0
    # The first checkpoint's writes fit (config.json, then 3 files sequential or 1 lockstep); the next do not.
    FullDisk(monkeypatch, allowed=4 if engine == "sequential" else 2)
    out = tmp_path / "run"
    status, lines = pgmj(capsys, "train", *flags, "--out", out)
    assert status == 2
    one_sentence(lines, str(out), "no space left on device", "free some space and run the same command again")
    monkeypatch.undo()
    assert leftovers(out) == []
    kept = torch.load(out / "checkpoint.pt", weights_only=True)
    assert len(kept["metrics"]) == 2 and not kept["finished"]
    assert pgmj(capsys, "train", "--resume", out, "--no-progress")[0] == 0
    assert metrics_without_wall_time(out) == metrics_without_wall_time(straight)


def _mount_tmpfs(folder: Path, size: str):
    folder.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {result.stderr.decode().strip()}")


@contextlib.contextmanager
def tmpfs(folder: Path, size: str):
    _mount_tmpfs(folder, size)
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def fill(folder: Path):
    """Fills the file system of `folder` to the last byte."""
    with open(folder / "filler", "wb", buffering=0) as file:
        for chunk in (b"\0" * 65536, b"\0" * 4096, b"\0"):
            with contextlib.suppress(OSError):
                while True:
                    file.write(chunk)


def test_a_real_full_disk_leaves_a_finished_run_as_it_was_and_it_extends_once_there_is_room(tmp_path, capsys):
    straight = tmp_path / "straight"
    assert pgmj(capsys, "train", *TINY_FLAGS, "--episodes", "6", "--out", straight)[0] == 0
    with tmpfs(tmp_path / "disk", "4m") as disk:
        out = disk / "run"
        assert pgmj(capsys, "train", *TINY_FLAGS, "--out", out)[0] == 0
        before = snapshot(out)
        fill(disk)
        status, lines = pgmj(capsys, "train", "--resume", out, "--episodes", "6", "--no-progress")
        assert status == 2
        one_sentence(lines, "no space left on device", str(out))
        assert snapshot(out) == before and leftovers(out) == []
        (disk / "filler").unlink()
        assert pgmj(capsys, "train", "--resume", out, "--episodes", "6", "--no-progress")[0] == 0
        assert metrics_without_wall_time(out) == metrics_without_wall_time(straight)


def test_a_folder_where_a_run_file_belongs_is_refused_before_training(finished_runs, tmp_path, capsys):
    out = copy_run(finished_runs, tmp_path)
    resave(out, metrics=torch.load(out / "checkpoint.pt", weights_only=True)["metrics"][:2])
    (out / "policy.pt").unlink()
    (out / "policy.pt").mkdir()
    before = snapshot(out)
    status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress")
    assert status == 2
    one_sentence(lines, f"{out / 'policy.pt'} is a folder", "move it away")
    assert snapshot(out) == before
    (out / "checkpoint.pt").unlink()
    (out / "checkpoint.pt").mkdir()
    one_sentence(pgmj(capsys, "train", "--resume", out, "--no-progress")[1], f"{out / 'checkpoint.pt'} is a folder")
    file_out = tmp_path / "plain-file"
    file_out.write_text("mine")
    one_sentence(pgmj(capsys, "train", *TINY_FLAGS, "--out", file_out)[1], f"{file_out} is a file")
    assert file_out.read_text() == "mine"


def test_every_os_fault_is_one_line_naming_the_path_and_what_to_do():
    cases = {errno.EACCES: "permission denied", errno.ENOSPC: "free some space", errno.EISDIR: "remove that folder",
             errno.EROFS: "writable file system", errno.EIO: "check the path and the disk"}
    for code, advice in cases.items():
        error = OSError(code, os.strerror(code), "/runs/x/checkpoint.pt")
        sentence = cli.error_sentence(error)
        assert sentence.startswith("/runs/x/checkpoint.pt: ") and advice in sentence and "\n" not in sentence
    assert cli.error_sentence(FileExistsError("R is being written by another process")) == \
        "R is being written by another process"


# ---------------------------------------------------------------------------------------------------------------------
# Videos: the old file stays until the new one is whole
# ---------------------------------------------------------------------------------------------------------------------

def _export(out, **kwargs):
    from pgmj.video import export_video

    return export_video("cartpole/balance", out, max_steps=20, width=64, height=48, progress=False, **kwargs)


def test_a_video_onto_a_real_full_disk_fails_in_one_sentence_and_keeps_the_good_file(tmp_path):
    with tmpfs(tmp_path / "disk", "200k") as disk:
        for name in ("v.mp4", "v.gif"):
            _export(disk / name)
            good = (disk / name).read_bytes()
            fill(disk)
            with pytest.raises(OSError) as error:
                _export(disk / name)
            assert error.value.errno == errno.ENOSPC and error.value.filename == str(disk / name)
            assert "no space left on device" in cli.error_sentence(error.value)
            assert (disk / name).read_bytes() == good and leftovers(disk) == []
            (disk / "filler").unlink()


@pytest.fixture
def ffmpeg_that(monkeypatch, tmp_path):
    """An ffmpeg that fails as told: "writes to /dev/full" (every write ENOSPC) or "stops after 3 frames" (and
    exits 0, as ffmpeg does on -frames:v); the frames are counted by the real one."""
    import imageio_ffmpeg

    real = imageio_ffmpeg.get_ffmpeg_exe()

    def make(fault):
        script = tmp_path / "ffmpeg"
        change = {"writes to /dev/full": 'args[-1]=/dev/full; args=("${args[@]:0:${#args[@]}-1}" -f mp4 /dev/full)',
                  "stops after 3 frames": 'last="${args[-1]}"; args=("${args[@]:0:${#args[@]}-1}" -frames:v 3 "$last")'}
        script.write_text(f'#!/bin/bash\nargs=("$@")\n{change[fault]}\nexec {real} "${{args[@]}}"\n')
        script.chmod(0o755)
        monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: str(script))

    return make


@pytest.mark.parametrize("fault,said", [("writes to /dev/full", "no space left on device"),
                                        ("stops after 3 frames", "decodes to 3 of its 21 frames")])
def test_ffmpegs_failure_or_a_short_file_never_replaces_the_old_video(tmp_path, ffmpeg_that, fault, said):
    out = tmp_path / "v.mp4"
    _export(out)
    good = out.read_bytes()
    ffmpeg_that(fault)
    with pytest.raises(OSError) as error:
        _export(out)
    assert error.value.filename == str(out) and said in cli.error_sentence(error.value).lower()
    assert out.read_bytes() == good and leftovers(tmp_path) == []


def test_a_video_out_that_is_a_folder_is_one_sentence_and_leaves_no_partial_file(tmp_path, capsys):
    folder = tmp_path / "clip.mp4"
    folder.mkdir()
    status, lines = pgmj(capsys, "video", "--task", "cartpole/balance", "--max-steps", "5", "--out", folder)
    assert status == 2
    one_sentence(lines, f"--out {folder} is a folder", "give the video a file name")
    from pgmj.video import AtomicVideoWriter

    with pytest.raises(ValueError, match="is a folder"):
        AtomicVideoWriter(folder, fps=10)
    assert list(folder.iterdir()) == [] and leftovers(tmp_path) == []


def test_no_figure_table_or_report_writer_bypasses_the_atomic_write():
    """Every PNG, table and report pgmj writes goes through pgmj.training.files (temp file, then rename)."""
    import re

    direct = re.compile(r"\.savefig\((?!buffer)|\.write_text\(|\.write_bytes\(|open\([^)]*[\"'][wa]b?[\"']|imwrite|mimwrite")
    allowed = {"pgmj/training/files.py", "pgmj/rendering/encoder.py",
               "pgmj/reference/vehicle.py"}  # the MJCF generator, a developer's tool below training's layer
    found = [f"{path.relative_to(REPO)}:{number}" for path in sorted((REPO / "pgmj").rglob("*.py"))
             if str(path.relative_to(REPO)) not in allowed
             for number, line in enumerate(path.read_text().splitlines(), 1) if direct.search(line)]
    assert found == []
