"""Progress in a log: one line per run every >= 10 s and one at the end, never one per episode."""

import io

import pytest

from pgmj.training import progress
from pgmj.training import tensorboard_scalars


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_log_progress_writes_at_most_one_line_per_interval():
    clock, out = Clock(), io.StringIO()
    bar = progress.LogProgress(total=1000, desc="ppo cartpole/balance s0", unit="ep", file=out, clock=clock)
    for episode in range(1000):
        clock.now += 0.1  # 100 s in all
        bar.update(1)
        bar.set_postfix(mean100=f"{episode:.1f}")
    bar.close()
    lines = out.getvalue().splitlines()
    assert 10 <= len(lines) <= 11  # every 10 s, plus the closing line
    assert lines[-1].startswith("ppo cartpole/balance s0: 1000/1000 ep in 100 s mean100=999.0")
    assert "\r" not in out.getvalue()


def test_progress_bar_is_plain_lines_when_stderr_is_not_a_terminal(monkeypatch):
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: False)
    assert isinstance(progress.progress_bar(total=3), progress.LogProgress)
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    from tqdm import tqdm

    bar = progress.progress_bar(total=3, file=io.StringIO())
    assert isinstance(bar, tqdm)
    bar.close()


def test_tensorboard_scalars_carry_the_csv_names(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    writer = tensorboard_scalars.EpisodeScalars(tmp_path, "run0")
    for episode in range(1, 4):
        writer.write({"episode": episode, "return": 10.0 * episode, "length": 10 * episode,
                      "running_reward": 0.5 * episode, "mean100": 10.0, "wall_time": 0.1 * episode,
                      "actor_loss": float("nan")})
    writer.close()
    events = EventAccumulator(str(tmp_path / "run0"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"return", "length", "running_reward", "mean100", "wall_time", "env_steps_per_s"} <= tags
    assert "actor_loss" not in tags  # NaN losses (no update that episode) are not written
    assert [s.value for s in events.Scalars("return")] == [10.0, 20.0, 30.0]
    assert events.Scalars("env_steps_per_s")[0].value == pytest.approx(200.0)


def test_tensorboard_missing_is_one_clear_error(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_tensorboard(name, *args, **kwargs):
        if name == "tensorboard":
            raise ImportError("no tensorboard")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_tensorboard)
    with pytest.raises(ValueError, match=r"pip install 'pgmj\[tensorboard\]'"):
        tensorboard_scalars.EpisodeScalars("somewhere", "run")
