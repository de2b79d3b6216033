"""Seeds in lockstep: N seeds of one agent on one task trained in one process, one batched forward a step.

| file          | job                                                                  |
|---------------|----------------------------------------------------------------------|
| `engine.py`   | the round loop, the run folders (`pgmj.training.loop`'s files), resume        |
| `nets.py`     | stacked per-seed weights; numpy acting from each seed's own sampler   |
| `learners.py` | each agent's loss and optimiser, batched over seeds, padded and masked |
| `groups.py`   | jobs grouped by (agent, task) and split over workers                  |

Each seed steps its own environment through `pgmj.training.adapters` (the task's own step).
`pgmj train` and `pgmj compare` use it unless given ``--sequential``.
"""

from pgmj.training.lockstep.engine import group_key, train_lanes

__all__ = ["group_key", "train_lanes"]
