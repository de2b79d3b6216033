"""TensorBoard scalars per episode, under the same names as ``metrics.csv``'s columns.

    pgmj train --task cartpole/balance --agent ppo --tensorboard runs/tb
    tensorboard --logdir runs/tb

One event folder per run (``DIR/<run name>``); each episode writes every
numeric column of its metrics row (return, length, running_reward, mean100,
the loss terms, …) as ``<column>`` at step = episode, plus ``env_steps_per_s``.
Needs the optional extra: ``pip install 'pgmj[tensorboard]'``.
"""

import math
from pathlib import Path


class TensorBoardUnavailableError(ValueError):
    """--tensorboard was asked for, but the tensorboard package is not installed."""


def check_available():
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        raise TensorBoardUnavailableError("--tensorboard needs the tensorboard package: "
                                          "pip install 'pgmj[tensorboard]'") from None


class EpisodeScalars:
    """Writes one metrics row per episode to a TensorBoard event file; a no-op when `folder` is None."""

    def __init__(self, folder, run_name: str):
        self.writer = None
        if folder is None:
            return
        check_available()
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(Path(folder) / run_name))
        self._last_steps = None
        self._last_time = None

    def write(self, row: dict):
        if self.writer is None:
            return
        episode = int(row["episode"])
        for name, value in row.items():
            if name == "episode" or not isinstance(value, (int, float)) or not math.isfinite(value):
                continue
            self.writer.add_scalar(name, value, global_step=episode)
        steps, wall = row.get("env_steps"), row.get("wall_time")
        if steps is None:
            steps = (self._last_steps or 0) + int(row.get("length", 0))
        if self._last_time is not None and wall is not None and wall > self._last_time:
            self.writer.add_scalar("env_steps_per_s", (steps - self._last_steps) / (wall - self._last_time),
                                   global_step=episode)
        self._last_steps, self._last_time = steps, wall

    def close(self):
        if self.writer is not None:
            self.writer.flush()
            self.writer.close()
            self.writer = None
