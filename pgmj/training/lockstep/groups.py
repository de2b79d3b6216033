"""Jobs [(TrainConfig, folder)] grouped for lockstep: one group per (agent, task), split over the workers.

A group's seeds run in one process (`train_lanes`); process-level parallelism
(the local pool, Ray) runs the groups. With fewer groups than two a worker, each
is split so that there are: groups (and seeds that stop once solved) differ in
length, and with one chunk a worker the shorter one's worker idles while the
longer runs (the full study's transfer: two groups of 20 lanes, 523 s and 385 s).
More chunks than that would cost batching: more lanes a process means fewer
forwards and updates a step.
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
    pieces = max(1, math.ceil(2 * workers / len(groups))) if groups and workers > 1 else 1
    out = []
    for members in groups.values():
        count = min(pieces, len(members))  # chunks of this group, their sizes as even as they can be
        bounds = [round(k * len(members) / count) for k in range(count + 1)]
        out += [members[bounds[k]:bounds[k + 1]] for k in range(count)]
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
