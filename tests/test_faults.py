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
import dataclasses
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
    """A finished tiny run (in root/"lockstep", the one loop's), to be copied by the tests that damage one."""
    root = tmp_path_factory.mktemp("runs")
    train(TrainConfig(**TINY), root / "lockstep", progress=False)
    return root


def copy_run(finished_runs, tmp_path, engine="lockstep", name="run") -> Path:
    folder = tmp_path / name
    shutil.copytree(finished_runs / engine, folder)
    return folder


def resave(folder, **changes):
    """checkpoint.pt with `changes`, saved as torch would; unfinished unless told."""
    state = torch.load(folder / "checkpoint.pt", weights_only=True)
    state.update({"finished": False, **changes})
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
            lines = [line for line in err.getvalue().splitlines() if line.strip() and "frame" not in line]
            said[name] = [status, lines]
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


@pytest.mark.parametrize("engine", ["lockstep"])
def test_a_full_disk_mid_run_is_one_sentence_and_the_kept_checkpoint_resumes_exactly(tmp_path, capsys, monkeypatch,
                                                                                     engine):
    flags = [*TINY_FLAGS, "--episodes", "6"]
    straight = tmp_path / "straight"
    assert pgmj(capsys, "train", *flags, "--out", straight)[0] == 0
    # The first checkpoint's writes fit (config.json, then checkpoint.pt); the next do not.
    FullDisk(monkeypatch, allowed=2)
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

    direct = re.compile(r"\.savefig\((?!buffer)|\.write_text\(|\.write_bytes\(|open\([^)]*[\"'][wa]b?[\"']"
                        r"|imwrite|mimwrite")
    allowed = {"pgmj/training/files.py", "pgmj/rendering/encoder.py",
               "pgmj/reference/vehicle.py"}  # the MJCF generator, a developer's tool below training's layer
    found = [f"{path.relative_to(REPO)}:{number}" for path in sorted((REPO / "pgmj").rglob("*.py"))
             if str(path.relative_to(REPO)) not in allowed
             for number, line in enumerate(path.read_text().splitlines(), 1) if direct.search(line)]
    assert found == []


# ---------------------------------------------------------------------------------------------------------------------
# A run's files belong to that run: foreign, truncated, ill-typed and hand-edited files
# ---------------------------------------------------------------------------------------------------------------------

def test_another_runs_checkpoint_copied_in_is_refused_in_one_sentence(finished_runs, tmp_path, capsys):
    out = copy_run(finished_runs, tmp_path)
    other = tmp_path / "other"
    train(TrainConfig(**{**TINY, "seed": 7}), other, progress=False)
    shutil.copy(other / "checkpoint.pt", out / "checkpoint.pt")
    before = snapshot(out)
    status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress")
    assert status == 2
    one_sentence(lines, f"{out / 'checkpoint.pt'} belongs to another run (seed 7, not 0)", "move it away")
    assert snapshot(out) == before
    assert torch.load(other / "checkpoint.pt", weights_only=True)["fingerprint"] != \
        torch.load(finished_runs / "lockstep" / "checkpoint.pt", weights_only=True)["fingerprint"]


@pytest.mark.parametrize("flags,named", [(["--agent", "reinforce", "--episodes", "40"], "--agent"),
                                         (["--seed", "3"], "--seed"), (["--task", "cartpole/balance"], "--task"),
                                         (["--lr", "0.1"], "--lr"),
                                         (["--out", "elsewhere"], "--out"), (["--episodes", "2"], "at least")])
def test_resume_with_a_flag_that_disagrees_with_the_run_is_refused_and_changes_nothing(finished_runs, tmp_path,
                                                                                       capsys, flags, named):
    out = copy_run(finished_runs, tmp_path)
    resave(out, metrics=torch.load(out / "checkpoint.pt", weights_only=True)["metrics"][:3])
    before = snapshot(out)
    status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress", *flags)
    assert status == 2
    one_sentence(lines, named)
    assert snapshot(out) == before


@pytest.mark.parametrize("engine", ["lockstep"])
def test_resume_episodes_extends_a_finished_run_exactly_and_records_it(finished_runs, tmp_path, capsys, engine):
    straight = tmp_path / "straight"
    train(TrainConfig(**{**TINY, "episodes": 7}), straight, progress=False)
    out = copy_run(finished_runs, tmp_path, engine)
    agreeing = ["--seed", "0", "--agent", "ppo"]  # flags that agree with the run are harmless
    assert pgmj(capsys, "train", "--resume", out, "--episodes", "7", "--no-progress", *agreeing)[0] == 0
    assert metrics_without_wall_time(out) == metrics_without_wall_time(straight)
    stored = json.loads((out / "config.json").read_text())
    assert stored["config"]["episodes"] == 7 and stored["episodes_changed"] == [[4, 7]]
    assert json.loads((out / "summary.json").read_text())["episodes"] == 7


def test_a_new_run_command_with_more_episodes_on_a_run_folder_says_how_to_extend_it(finished_runs, tmp_path, capsys):
    out = copy_run(finished_runs, tmp_path)
    before = snapshot(out)
    status, lines = pgmj(capsys, "train", *TINY_FLAGS, "--episodes", "9", "--out", out)
    assert status == 2
    one_sentence(lines, f"already holds this run with 4 episodes", f"pgmj train --resume {out} --episodes 9")
    assert snapshot(out) == before


def test_raising_episodes_in_a_finished_runs_config_json_extends_it(finished_runs, tmp_path, capsys):
    straight = tmp_path / "straight"
    train(TrainConfig(**{**TINY, "episodes": 6}), straight, progress=False)
    out = copy_run(finished_runs, tmp_path)
    document = json.loads((out / "config.json").read_text())
    document["config"]["episodes"] = 6
    (out / "config.json").write_text(json.dumps(document))
    assert pgmj(capsys, "train", "--resume", out, "--no-progress")[0] == 0
    assert metrics_without_wall_time(out) == metrics_without_wall_time(straight)


@pytest.mark.parametrize("cut", ["mid-number", "mid-line", "header only", "empty"])
def test_a_cut_metrics_csv_is_never_read_as_it_is_and_resume_rebuilds_it(finished_runs, tmp_path, capsys, cut):
    out = copy_run(finished_runs, tmp_path)
    whole = (out / "metrics.csv").read_text()
    lines = whole.splitlines(keepends=True)
    cuts = {"mid-number": whole[:whole.rindex(".") + 3], "mid-line": "".join(lines[:-1]) + lines[-1].split(",")[0],
            "header only": lines[0], "empty": ""}
    (out / "metrics.csv").write_text(cuts[cut])
    if cut in ("mid-number", "mid-line", "empty"):
        with pytest.raises(ValueError, match="metrics.csv (is cut or corrupt at line|has no)") as error:
            read_metrics(out, "running_reward")
        assert f"pgmj train --resume {out}" in str(error.value)
    assert pgmj(capsys, "train", "--resume", out, "--no-progress")[0] == 0
    assert (out / "metrics.csv").read_text() == whole


def test_compare_rebuilds_a_cut_metrics_csv_before_it_plots(tmp_path, capsys):
    args = ["compare", "--agents", "ppo", "--seeds", "2", "--episodes", "3", "--criterion", "none", "--workers", "1",
            "--out", tmp_path / "cmp"]
    assert pgmj(capsys, *args)[0] == 0
    metrics = tmp_path / "cmp" / "ppo-default" / "seed1" / "metrics.csv"
    whole = metrics.read_text()
    metrics.write_text(whole[:-7])  # cut mid-line: the TypeError of issue 24
    assert pgmj(capsys, *args)[0] == 0
    assert metrics.read_text() == whole


DAMAGES = {  # what a hand, a bug or another program could leave in a checkpoint -> what the sentence says
    "optimizer a list": (dict(optimizer=[1, 2]), "optimizer is not a mapping"),
    "metrics an int": (dict(metrics=5), "metrics are not a list of rows"),
    "a metrics row cut": (dict(metrics=[[1, 20.0, 20]]), "metrics row 1 is not"),
    "a metrics row of text": (dict(metrics=[["1", "a", "b", "c", "d", "e", "f", "g", "h"]]), "metrics row 1 is not"),
    "running_reward text": (dict(running_reward="high"), "running_reward is not a finite number"),
    "solved_at past the end": (dict(solved_at=99), "solved_at is not none or an episode"),
    "wall_time negative": (dict(wall_time=-1.0), "wall_time is not a non-negative number"),
    "finished a string": (dict(finished="yes"), "finished is not true or false"),
    "torch_rng floats": (dict(torch_rng=torch.zeros(3)), "torch_rng is not a byte tensor"),
    "config a list": (dict(config=[1]), "holds no run configuration"),
    "action_spec garbage": (dict(action_spec={"kind": 3}), "observation size or action spec"),
    "weights misshapen": (dict(agent={"x": torch.zeros(1)}), "saved weights do not fit"),
}
LOCKSTEP_DAMAGES = {
    "sampler_rng garbage": (dict(sampler_rng="{"), "sampler_rng is not a PCG64 state"),
    "lockstep optimiser a list": (dict(optimizer={"lockstep": [1]}), "optimiser state has no step count"),
    "lockstep optimiser misshapen": (dict(optimizer={"lockstep": {"step": 2.0, "value.bias": {
        "exp_avg": torch.zeros(5), "exp_avg_sq": torch.zeros(5)}}}), "optimiser state does not fit parameter"),
}


@pytest.mark.parametrize("engine,damage", [("lockstep", d) for d in DAMAGES]
                         + [("lockstep", d) for d in LOCKSTEP_DAMAGES])
def test_a_checkpoint_with_entries_of_the_wrong_type_is_one_sentence(finished_runs, tmp_path, capsys, engine, damage):
    changes, said = {**DAMAGES, **LOCKSTEP_DAMAGES}[damage]
    out = copy_run(finished_runs, tmp_path, engine)
    rows = torch.load(out / "checkpoint.pt", weights_only=True)["metrics"]
    resave(out, **{"metrics": rows[:2], "solved_at": None, **changes})
    before = snapshot(out)
    status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress")
    assert status == 2
    one_sentence(lines, str(out / "checkpoint.pt"), said)
    assert snapshot(out) == before


@pytest.mark.parametrize("engine", ["lockstep"])
def test_a_checkpoint_with_nan_weights_is_refused_and_never_called_good(finished_runs, tmp_path, capsys, engine):
    out = copy_run(finished_runs, tmp_path, engine)
    state = torch.load(out / "checkpoint.pt", weights_only=True)
    name = next(iter(state["agent"]))
    state["agent"][name] = torch.full_like(state["agent"][name], float("nan"))
    resave(out, agent=state["agent"], metrics=state["metrics"][:2])
    status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress")
    assert status == 2
    line = one_sentence(lines, f"the saved weights {name} are not finite", "start the run again")
    assert "good" not in line


HAND_EDITS = {  # config.json's "config" edited -> the field the sentence names
    "seed": ("zero", "field 'seed'"), "episodes": (-5, "field 'episodes'"), "agent": (["ppo"], "field 'agent'"),
    "task": ("cartpole/juggle", "field 'task'"), "until_solved": ("yes", "field 'until_solved'"),
    "env_wrapper": (5, "field 'env_wrapper'"), "engine": ("gpu", "field 'engine'"),
    "hyper_parameters": ({"lr": "fast"}, "--lr"), "criterion": (195, "field 'criterion'"),
    "preset": ({}, "field 'preset'"), "colour": ("blue", "unknown field 'colour'"),
}


@pytest.mark.parametrize("field", HAND_EDITS)
def test_a_hand_edited_config_json_is_one_sentence_naming_the_field(finished_runs, tmp_path, capsys, field):
    value, named = HAND_EDITS[field]
    out = copy_run(finished_runs, tmp_path)
    document = json.loads((out / "config.json").read_text())
    document["config"][field] = value
    (out / "config.json").write_text(json.dumps(document))
    status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress")
    assert status == 2
    one_sentence(lines, str(out / "config.json"), named)
    (out / "config.json").write_text('{"config": {"task": ')
    one_sentence(pgmj(capsys, "train", "--resume", out, "--no-progress")[1], "is not valid JSON (line 1")


def test_flags_out_of_range_name_the_flag(tmp_path, capsys):
    for flags, named in ((["--seed", str(2**64)], "--seed: must be an integer from 0 to 2**32 - 1"),
                         (["--seed", str(2**32)], "--seed:"),
                         (["--seed", "-1"], "--seed:"), (["--checkpoint-every", "0"], "--checkpoint-every:"),
                         (["--agent", "ppo:fast"], "--agent: unknown preset 'fast'")):
        status, lines = pgmj(capsys, "train", *TINY_FLAGS, *flags, "--out", tmp_path / "run")
        assert status == 2
        one_sentence(lines, named)
    assert not (tmp_path / "run").exists()
    assert pgmj(capsys, "train", *TINY_FLAGS, "--seed", str(2**32 - 1), "--out", tmp_path / "big")[0] == 0


@pytest.mark.parametrize("wrapper,said", [("os:getcwd", "cannot be called with an environment"),
                                          ("math:pi", "is a float, not a function"),
                                          ("builtins:str", "returned a str, not a dm_env environment"),
                                          ("no_such_module:f", "cannot import env_wrapper")])
def test_an_env_wrapper_that_is_not_one_is_a_sentence_and_writes_nothing(tmp_path, capsys, wrapper, said):
    status, lines = pgmj(capsys, "train", *TINY_FLAGS, "--env-wrapper", wrapper, "--out", tmp_path / "run")
    assert status == 2
    one_sentence(lines, f"env_wrapper {wrapper!r}", said)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("task_kwargs,said", [
    ({"colour": "red"}, "task_kwargs ['colour'] do not fit cartpole/balance"),
    ({"random": "seven"}, "task_kwargs ['random'] do not fit"),
    ({"theta_threshold": "wide"}, "do not fit"),
    ({"time_limit": 0}, "time_limit is a positive number of seconds (inf: no time limit, as dm_control's default), got 0"),
    ({"time_limit": -1}, "got -1"), ({"time_limit": float("nan")}, "got nan"), ({"time_limit": "10"}, "got '10'"),
    ({"time_limit": 0.001}, "shorter than one control step of cartpole/balance (0.02 s)"),
])
def test_load_refuses_task_kwargs_it_cannot_use_with_a_value_error_naming_them(task_kwargs, said):
    import pgmj

    with pytest.raises(ValueError) as error:
        pgmj.load("cartpole", "balance", task_kwargs=task_kwargs)
    assert said in str(error.value)
    assert pgmj.load("cartpole", "balance", task_kwargs={"time_limit": 0.02})._step_limit == 1
    endless = pgmj.load("cartpole", "balance", task_kwargs={"time_limit": float("inf")})  # dm_control's own default
    endless.reset()
    assert endless.step_limit == float("inf") and endless.step(0).reward == 1.0


# ---------------------------------------------------------------------------------------------------------------------
# The run folder is owned before it is judged
# ---------------------------------------------------------------------------------------------------------------------

def _train_process(out, seed, *flags):
    return subprocess.Popen([sys.executable, "-m", "pgmj.cli", "train", *TINY_FLAGS, "--seed", str(seed), *flags,
                             "--out", str(out)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})


@pytest.mark.slow  # 8 processes importing torch: 124 s on 2 busy cores
def test_eight_processes_raced_onto_one_fresh_folder_one_trains_the_others_are_refused(tmp_path):
    out = tmp_path / "run"
    racers = [_train_process(out, seed) for seed in range(8)]
    results = [(racer.wait(timeout=300), racer.stdout.read(), racer.stderr.read()) for racer in racers]
    winners = [seed for seed, (status, _, _) in enumerate(results) if status == 0]
    assert len(winners) == 1, results
    for seed, (status, _, err) in enumerate(results):
        if seed != winners[0]:
            assert status == 2, err
            one_sentence(err.splitlines(), str(out))
            assert "being written by another process" in err or "already holds a different run" in err, err
    (winner,) = winners
    assert json.loads((out / "config.json").read_text())["config"]["seed"] == winner
    checkpoint = torch.load(out / "checkpoint.pt", weights_only=True)
    assert checkpoint["config"]["seed"] == winner and checkpoint["finished"] and len(checkpoint["metrics"]) == 4
    alone = tmp_path / "alone"
    train(load_config(out), alone, progress=False)
    assert metrics_without_wall_time(out) == metrics_without_wall_time(alone) and leftovers(out) == []


def test_a_run_that_passed_the_first_look_is_judged_again_holding_the_lock(tmp_path, capsys, monkeypatch):
    """The window of issue 24's race, made certain: another run takes the fresh folder between this run's first
    look at it and its taking the lock. This run must see it there and leave it alone."""
    real_enter = files.RunLock.__enter__

    def another_run_got_there_first(lock):
        if not (out / "config.json").exists():
            monkeypatch.setattr(files.RunLock, "__enter__", real_enter)
            train(TrainConfig(**{**TINY, "seed": 5}), out, progress=False)
        return real_enter(lock)

    for engine_flags in ([],):
        out = tmp_path / f"run{len(engine_flags)}"
        monkeypatch.setattr(files.RunLock, "__enter__", another_run_got_there_first)
        status, lines = pgmj(capsys, "train", *TINY_FLAGS, *engine_flags, "--out", out)
        assert status == 2
        one_sentence(lines, f"{out} already holds a different run (config differs in ")
        assert json.loads((out / "config.json").read_text())["config"]["seed"] == 5
        assert torch.load(out / "checkpoint.pt", weights_only=True)["config"]["seed"] == 5


def test_stale_temp_files_of_a_killed_writer_are_removed_by_the_next_owner(finished_runs, tmp_path, capsys):
    out = copy_run(finished_runs, tmp_path)
    stale = [out / ".checkpoint.pt.k1ll3d.tmp", out / ".metrics.csv.x.tmp"]
    for path in stale:
        path.write_bytes(b"half")
    mine = out / ".notes.txt.tmp"  # not a run file's: left alone
    mine.write_text("mine")
    assert pgmj(capsys, "train", "--resume", out, "--no-progress")[0] == 0
    assert not any(p.exists() for p in stale) and mine.read_text() == "mine"


# ---------------------------------------------------------------------------------------------------------------------
# SIGKILL and SIGTERM at seeded random points
# ---------------------------------------------------------------------------------------------------------------------

def assert_consistent(run):
    """A run folder as a kill may leave it: no temp file under a final name; what there is loads and agrees."""
    if (run / "checkpoint.pt").exists():
        checkpoint = torch.load(run / "checkpoint.pt", weights_only=True)
        assert checkpoint["format"] == "pgmj-checkpoint" and checkpoint["fingerprint"]
        if (run / "summary.json").exists() and checkpoint["finished"]:
            assert json.loads((run / "summary.json").read_text())["episodes"] == len(checkpoint["metrics"])
    if (run / "config.json").exists():
        load_config(run)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("engine", ["lockstep"])
def test_sigterm_at_a_seeded_random_write_removes_its_temp_file_and_resume_is_exact(tmp_path, capsys, monkeypatch,
                                                                                   engine, seed):
    """SIGTERM under ``pgmj train`` is KeyboardInterrupt (`pgmj.cli`); here it arrives in the middle of the
    k-th atomic write, k drawn from `seed`, before or after its rename."""
    import random

    flags = [*TINY_FLAGS, "--episodes", "6"]
    straight = tmp_path / "straight"
    assert pgmj(capsys, "train", *flags, "--out", straight)[0] == 0
    draw = random.Random(seed)
    at, where = draw.randint(1, 6), draw.choice(["write", "rename"])
    calls = {"write": 0, "rename": 0}
    real_replace, real_fsync = os.replace, os.fsync

    def interrupted(name, real):
        def call(*args):
            calls[name] += 1
            if calls[name] == at:
                raise KeyboardInterrupt("signal 15")
            return real(*args)
        return call

    monkeypatch.setattr(files.os, "fsync" if where == "write" else "replace",
                        interrupted(where, real_fsync if where == "write" else real_replace))
    out = tmp_path / "run"
    status, lines = pgmj(capsys, "train", *flags, "--out", out)
    monkeypatch.undo()
    if calls[where] >= at:
        assert status == 130 and lines[-1] == "pgmj train: interrupted"
    assert leftovers(out) == []
    assert_consistent(out)
    assert pgmj(capsys, "train", *flags, "--out", out)[0] == 0  # the same command again resumes the run
    assert metrics_without_wall_time(out) == metrics_without_wall_time(straight)


def _wait_for(path: Path, process, timeout=300.0):
    import time

    deadline = time.monotonic() + timeout
    while not path.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)


def _wait_for_lock(folder: Path, process, timeout=300.0):
    import time

    deadline = time.monotonic() + timeout
    while process.poll() is None and time.monotonic() < deadline:
        with contextlib.suppress(OSError):
            if (folder / ".lock").read_text().strip() == str(process.pid):
                return
        time.sleep(0.05)


@pytest.mark.slow  # a process start per kill: about 15 s each on 2 busy cores
def test_sigkill_and_sigterm_at_seeded_random_points_of_pgmj_train_lose_nothing(tmp_path, capsys):
    import random
    import signal
    import time

    flags = ["--episodes", "40", "--checkpoint-every", "3"]
    straight = tmp_path / "straight"
    out = tmp_path / "run"
    draw = random.Random(24)
    for kill in range(6):
        process = _train_process(out, 0, *flags)  # the same command again resumes the run
        _wait_for_lock(out, process)  # the process holds the run: its signal handler is in place
        time.sleep(draw.uniform(0.0, 3.0))
        sent = draw.choice([signal.SIGKILL, signal.SIGTERM])
        process.send_signal(sent)
        status = process.wait(timeout=120)
        assert status in (0, -signal.SIGKILL, 130), (sent, status, process.stderr.read())
        if sent == signal.SIGTERM and status == 130:
            assert leftovers(out) == []
        assert_consistent(out)
    assert pgmj(capsys, "train", *TINY_FLAGS, *flags, "--out", out)[0] == 0
    assert leftovers(out) == []
    assert pgmj(capsys, "train", *TINY_FLAGS, *flags, "--out", straight)[0] == 0
    assert metrics_without_wall_time(out) == metrics_without_wall_time(straight)


@pytest.mark.slow  # a tiny study, killed, then run again: a few minutes on 2 cores
@pytest.mark.parametrize("signal_name", ["SIGKILL", "SIGTERM"])
def test_a_tiny_study_killed_at_a_seeded_random_point_runs_again_to_a_whole_report(tmp_path, signal_name):
    import random
    import signal
    import time

    from pgmj.study import study

    sys.path.insert(0, str(REPO / "tests"))
    from test_study import TINY as TINY_STUDY

    out = tmp_path / "study"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(REPO / "tests")!r})
        from pathlib import Path
        from test_study import TINY
        from pgmj.study import study
        out = Path({str(out)!r})
        study.run_study(out, TINY, 1, "local", 1, None, out / "videos", quick=True)
    """)
    process = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(REPO)})
    _wait_for(out / "runs", process)
    time.sleep(random.Random(f"{signal_name}-24").uniform(2.0, 20.0))
    process.send_signal(getattr(signal, signal_name))
    process.wait(timeout=120)
    finished_before = {p.parent: p.stat().st_mtime_ns for p in out.glob("runs/**/summary.json")}
    for run in {p.parent for p in out.glob("runs/**/config.json")}:
        assert_consistent(run)
    report = study.run_study(out, TINY_STUDY, 1, "local", 1, None, out / "videos", quick=True)
    assert "## Findings" in report.read_text() and leftovers(out) == []
    assert {p: (p / "summary.json").stat().st_mtime_ns for p in finished_before} == finished_before
    for metrics in out.glob("runs/**/metrics.csv"):
        run = metrics.parent
        checkpoint = torch.load(run / "checkpoint.pt", weights_only=True)
        assert len(read_metrics(run, "return")) == len(checkpoint["metrics"]) and checkpoint["finished"]


# ---------------------------------------------------------------------------------------------------------------------
# A seeded fuzz of config.json and of checkpoint contents: a sentence or a run, never a traceback
# ---------------------------------------------------------------------------------------------------------------------

hypothesis = pytest.importorskip("hypothesis")
strategies = hypothesis.strategies
FUZZ = hypothesis.settings(max_examples=60, deadline=None, derandomize=True, database=None,
                           suppress_health_check=list(hypothesis.HealthCheck))
JSON_VALUES = strategies.recursive(
    strategies.none() | strategies.booleans() | strategies.integers(-2**70, 2**70)
    | strategies.floats(allow_nan=True, allow_infinity=True) | strategies.text(max_size=12)
    | strategies.sampled_from(["ppo", "cartpole/balance_v0", "lockstep", "default", "paper", "gym:CartPole-v1",
                               "os:getcwd", "ppo:paper", ""]),
    lambda children: strategies.lists(children, max_size=3) | strategies.dictionaries(strategies.text(max_size=6),
                                                                                      children, max_size=3),
    max_leaves=6)
CONFIG_FIELDS = ("task", "agent", "preset", "seed", "episodes", "criterion", "until_solved", "checkpoint_every",
                 "env_wrapper", "init_from", "hyper_parameters", "engine", "an_unknown_field")


def _fresh_copy(finished_runs, engine="lockstep") -> Path:
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="pgmj-fuzz-")) / "run"
    shutil.copytree(finished_runs / engine, folder)
    return folder


@FUZZ
@hypothesis.given(edits=strategies.dictionaries(strategies.sampled_from(CONFIG_FIELDS), JSON_VALUES, min_size=1,
                                                max_size=4))
def test_fuzzed_config_json_gives_a_config_or_one_sentence_naming_the_file(finished_runs, edits):
    out = _fresh_copy(finished_runs)
    try:
        document = json.loads((out / "config.json").read_text())
        document["config"].update(edits)
        (out / "config.json").write_text(json.dumps(document))
        try:
            config = load_config(out)
        except ValueError as error:
            assert str(out / "config.json") in str(error) and "\n" not in str(error)
            return
        assert TrainConfig(**dataclasses.asdict(config)) == config  # what it accepts, it writes back the same
    finally:
        shutil.rmtree(out.parent)


@FUZZ
@hypothesis.given(data=strategies.binary(max_size=40) | strategies.text(max_size=40).map(str.encode)
                  | strategies.sampled_from([b'{"config": {"seed": 1e400}}', b'{"config": [', b"[]", b"\xff\xfe{}"]))
def test_fuzzed_config_json_bytes_are_one_sentence(tmp_path_factory, data):
    out = tmp_path_factory.mktemp("fuzzed")
    (out / "config.json").write_bytes(data)
    try:
        load_config(out)
    except ValueError as error:
        assert str(out / "config.json") in str(error) and "\n" not in str(error)
    else:
        assert isinstance(json.loads(data)["config"], dict)  # it was a whole config.json after all


CHECKPOINT_VALUES = strategies.recursive(
    strategies.none() | strategies.booleans() | strategies.integers(-10, 10**6) | strategies.floats()
    | strategies.text(max_size=8) | strategies.sampled_from([torch.zeros(3), torch.zeros(2, dtype=torch.uint8),
                                                             torch.full((4,), float("nan"))]),
    lambda children: strategies.lists(children, max_size=3) | strategies.dictionaries(strategies.text(max_size=6),
                                                                                      children, max_size=3),
    max_leaves=5)
CHECKPOINT_ENTRIES = ("agent", "config", "observation_size", "action_spec", "optimizer", "torch_rng", "metrics",
                      "running_reward", "solved_at", "wall_time", "finished", "sampler_rng", "fingerprint", "format")


@hypothesis.settings(FUZZ, max_examples=24)  # each example resumes a run: ~0.6 s
@hypothesis.given(engine=strategies.sampled_from(["lockstep"]),
                  edits=strategies.dictionaries(strategies.sampled_from(CHECKPOINT_ENTRIES), CHECKPOINT_VALUES,
                                                min_size=1, max_size=3))
def test_fuzzed_checkpoint_contents_resume_or_give_one_sentence_never_a_traceback(finished_runs, capsys, engine,
                                                                                  edits):
    out = _fresh_copy(finished_runs, engine)
    try:
        rows = torch.load(out / "checkpoint.pt", weights_only=True)["metrics"]
        resave(out, **{"metrics": rows[:3], "solved_at": None, **edits})
        before = snapshot(out)
        status, lines = pgmj(capsys, "train", "--resume", out, "--no-progress")  # any other exception fails here
        if status == 2:
            one_sentence(lines, "pgmj train: error: ")
            assert snapshot(out) == before
        else:
            assert status == 0 and len(read_metrics(out, "return")) == 4
    finally:
        shutil.rmtree(out.parent)
