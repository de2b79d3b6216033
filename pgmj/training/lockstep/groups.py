"""Jobs [(TrainConfig, folder)] grouped for lockstep: one group per (agent, task), split over the workers.

A group's seeds run in one process (`train_lanes`); process-level parallelism
(the local pool, Ray) runs the groups. A group is split into as many chunks as
keep every worker busy, no more: more lanes a process means fewer forwards and
updates a step.
"""

import math

from pgmj.training.lockstep.engine import group_key, train_lanes


def chunks(jobs, workers: int) -> list[list[int]]:
    """Indices into `jobs`: each lockstep group (split when there are fewer groups than workers); a sequential
    job alone."""
    groups = {}
    for index, (config, _) in enumerate(jobs):
        key = group_key(config) if config.engine == "lockstep" else ("sequential", index)
        groups.setdefault(key, []).append(index)
    pieces = max(1, math.ceil(workers / len(groups))) if groups else 1
    out = []
    for members in groups.values():
        size = math.ceil(len(members) / min(pieces, len(members)))
        out += [members[k:k + size] for k in range(0, len(members), size)]
    return out


def run_chunk(payload, progress: bool = False, position=None, evaluate_checkpoints: bool = False,
              tensorboard=None) -> list:
    """[(config fields, folder)] of one chunk -> each run's summary, or the exception that stopped it.

    `evaluate_checkpoints` and `tensorboard` as in `pgmj.training.loop.train`."""
    from pgmj.training.config import TrainConfig
    from pgmj.training.loop import train

    configs = [(TrainConfig(**fields), folder) for fields, folder in payload]
    if configs[0][0].engine != "lockstep":
        results = []
        for config, folder in configs:
            try:
                results.append(train(config, folder, progress=progress, position=position,
                                     evaluate_checkpoints=evaluate_checkpoints, tensorboard=tensorboard))
            except Exception as error:  # noqa: BLE001  (returned, as lockstep's are)
                results.append(error)
        return results
    return train_lanes(configs, progress=progress, position=position, evaluate_checkpoints=evaluate_checkpoints,
                       tensorboard=tensorboard)
