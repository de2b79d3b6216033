"""The one process pool: where many training runs execute, local processes or Ray tasks.

``pgmj compare`` (`pgmj.training.compare.run_seeds`) and ``pgmj study`` both run their jobs here.
Each job is one (TrainConfig, folder) pair. Jobs of one agent and task are grouped into chunks
(`chunks`), each trained together by `pgmj.training.loop.train_seeds` in one process, which resumes a
folder that holds the same run and returns at once for a finished one. A job that raises is reported as failed
(its result holds the error); the others go on.

| backend | how                                                                                  |
|---------|--------------------------------------------------------------------------------------|
| local   | a process pool of ``workers`` processes on this machine, each forked from one server process that imported the training modules once (`pool_context`: "forkserver"; "spawn" where the platform has none) |
| ray     | one Ray task per job (1 CPU each); ``ray.init(address=...)`` from ``--ray-address`` or RAY_ADDRESS, else a local Ray instance of ``workers`` CPUs |

Runs are deterministic per seed on CPU, so both backends give the same metrics.

A Ray node that dies (its raylet, its machine) takes its running tasks with it; Ray runs each again
elsewhere, up to `RAY_TASK_RETRIES` times, and the run folders make that safe: a run resumes from its
checkpoint, or starts again where it had none, and one stopped after its final checkpoint is finished
(`pgmj.training.loop`); the temp files of a write it was killed in are ignored. A task run
again first waits, up to `DEAD_WRITER_WAIT` s, for the locks of its folders (a flock: the kernel
releases it when the process that held it dies) so that a worker of the dead node still exiting is not
taken for another writer. A task that fails on every try is reported as its runs' failure.
"""

import concurrent.futures
import dataclasses
import functools
import math
import multiprocessing
import os
import time

from tqdm import tqdm

from pgmj.training import progress as progress_lines
from pgmj.training.progress import progress_bar

BACKENDS = ("local", "ray")
RAY_TASK_RETRIES = 3  # tries after the first when a task's worker or node dies (Ray's default, stated)
DEAD_WRITER_WAIT = 60.0  # s; a dead node's last worker was gone 2.4 s after its raylet (tests/test_ray_cluster.py)


def _init_worker(lock):
    """Pool initializer: every worker's bars share one tqdm lock, so their lines do not tear."""
    tqdm.set_lock(lock)


def run_job(config_fields: dict, folder: str, progress: bool = True, evaluate_checkpoints: bool = False,
            tensorboard=None, position=None) -> dict:
    """One training run; never raises (a failure is returned, so it cannot lose the others).

    `evaluate_checkpoints`: a greedy evaluation at every checkpoint (`pgmj.training.evaluation`), as the study does."""
    from pgmj.training.config import TrainConfig
    from pgmj.training.loop import train

    try:
        summary = train(TrainConfig(**config_fields), folder, progress=progress, position=position,
                        evaluate_checkpoints=evaluate_checkpoints, tensorboard=tensorboard)
        return {"folder": folder, "ok": True, "summary": summary}
    except Exception as error:  # noqa: BLE001  (reported in the study's table)
        return _failed(folder, error)


def _failed(folder, error) -> dict:
    return {"folder": folder, "ok": False, "error": f"{type(error).__name__}: {error}", "exception": error}


def chunks(jobs, workers: int) -> list[list[int]]:
    """Indices into `jobs` [(TrainConfig, folder)]: the seeds of each (agent, task) group (`loop.group_key`),
    split when there are fewer groups than two a worker. Groups (and seeds that stop once solved) differ in
    length, and with one chunk a worker the shorter one's worker idles while the longer runs (the full study's
    transfer: two groups of 20 seeds, 523 s and 385 s). More chunks than that would cost batching: more seeds
    a process means fewer forwards and updates a step."""
    from pgmj.training.loop import group_key

    groups = {}
    for index, (config, _) in enumerate(jobs):
        groups.setdefault(group_key(config), []).append(index)
    pieces = max(1, math.ceil(2 * workers / len(groups))) if groups and workers > 1 else 1
    out = []
    for members in groups.values():
        count = min(pieces, len(members))  # chunks of this group, their sizes as even as they can be
        bounds = [round(k * len(members) / count) for k in range(count + 1)]
        out += [members[bounds[k]:bounds[k + 1]] for k in range(count)]
    return out


def run_chunk_job(payload, progress: bool = True, evaluate_checkpoints: bool = False, tensorboard=None,
                  positions=None, threads: int | None = None) -> list[dict]:
    """A chunk of runs [(config fields, folder)] of one agent and task (`chunks`), trained together in one process
    (`pgmj.training.loop.train_seeds`); each result as `run_job` gives it.

    `positions`: a queue of free terminal lines (1, 2, ...), one per worker; the chunk's bars take one while it runs.
    `threads`: the physics' threads (`pgmj.training.loop.train_seeds`)."""
    from pgmj.training.config import TrainConfig
    from pgmj.training.loop import train_seeds

    position = positions.get() if positions is not None else None
    try:
        configs = [(TrainConfig(**fields), folder) for fields, folder in payload]
        results = train_seeds(configs, progress=progress, position=position,
                              evaluate_checkpoints=evaluate_checkpoints, tensorboard=tensorboard, threads=threads)
    except Exception as error:  # noqa: BLE001  (every run of the chunk is reported failed)
        results = [error] * len(payload)
    finally:
        if positions is not None:
            positions.put(position)
    return [_failed(folder, r) if isinstance(r, Exception)
            else {"folder": folder, "ok": True, "summary": r} for (_, folder), r in zip(payload, results)]


def _describe(result) -> str:
    if not result["ok"]:
        return f"{result['folder']}: FAILED ({result['error']})"
    summary = result["summary"]
    solved = f"solved at {summary['episodes_to_solve']}" if summary["solved"] else "not solved"
    greedy = summary.get("evaluation")
    greedy = f", greedy return {greedy['mean']:.1f}" if greedy and greedy.get("mean") is not None else ""
    return f"{result['folder']}: {solved}, {summary['episodes']} episodes{greedy}, {summary['wall_time']:.1f} s"


def physics_threads(backend: str, workers: int) -> int | None:
    """Each chunk's physics threads (`pgmj.tasks.vector.EnvBatch`): a Ray task's one CPU, a local worker's share
    of this machine's CPUs (more threads than cores hand the GIL over through a busy scheduler: with 2 threads in
    each of 2 workers on 2 cores, the cart-pole's 50-seed, 100-episode compare of ppo took 137 s, where a0e12d3's
    loop, one env at a time, took 53 s), or (one process) None, every CPU."""
    if backend == "ray":
        return 1
    if workers <= 1:
        return None
    return max(1, len(os.sched_getaffinity(0)) // workers)


# What a worker imports to train: the forkserver imports these once, and each worker is forked from it.
WORKER_MODULES = ("pgmj.training.pool", "pgmj.training.loop", "pgmj.tasks.vector")


def pool_context():
    """The local pool's multiprocessing context: "forkserver", its server preloading `WORKER_MODULES`, so that a
    worker starts in milliseconds where a spawned one imports torch, MuJoCo and dm_control again (about 2 s of CPU
    each: a 4-seed ``pgmj compare --workers 2`` of reinforce:paper took 10.2 s spawned, 5.6 s forked); "spawn" where
    the platform has no forkserver (Windows). The server forks before any torch op or thread of pgmj's has run."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(WORKER_MODULES))
    return context


def in_processes(calls, workers: int, description: str, unit: str = "drive") -> list:
    """[function(*arguments)] of `calls` [(function, arguments)], in order, under a progress bar: in `workers`
    processes of `pool_context`, or in this one for one worker (the same results where each call has its own seeds,
    as the study's drives and evaluations do)."""
    bar = progress_bar(total=len(calls), desc=description, unit=unit)
    results = []
    if workers <= 1:
        for function, arguments in calls:
            results.append(function(*arguments))
            bar.update(1)
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=pool_context()) as executor:
            for future in [executor.submit(function, *arguments) for function, arguments in calls]:
                results.append(future.result())
                bar.update(1)
    bar.close()
    return results


def start_worker_server(argv) -> bool:
    """Starts the forkserver of `pool_context` now, for a command line (``pgmj compare``, ``pgmj study``) whose
    `argv` asks for local workers (no ``--help``, ``--backend ray`` or ``--workers 1``), so that it imports
    `WORKER_MODULES` while the command imports its own (about 0.8 s of a 4-seed compare's 5.6 s, measured); True
    if it was started. The server is only a head start: a pool starts it anyway where this did not."""
    words = " ".join(argv).replace("=", " ").split()
    pairs = set(zip(words, words[1:]))
    if {"-h", "--help"} & set(words) or ("--backend", "ray") in pairs or ("--workers", "1") in pairs \
            or "forkserver" not in multiprocessing.get_all_start_methods():
        return False
    from multiprocessing import forkserver

    pool_context()
    forkserver.ensure_running()
    return True


def run_jobs(jobs, backend="local", workers=2, ray_address=None, description="runs",
             evaluate_checkpoints=False, tensorboard=None, progress=True, report=None) -> list[dict]:
    """Runs [(TrainConfig, folder)]; returns their results in order (dicts: folder, ok, summary or error).

    `description`: a progress bar over the runs under that name (None: none). `progress`: each run's own
    bar (or log lines). `report(result)` is called as each run ends (default: one line, `_describe`)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    options = {"evaluate_checkpoints": evaluate_checkpoints, "tensorboard": tensorboard, "progress": progress,
               "threads": physics_threads(backend, workers)}
    payload = [(dataclasses.asdict(config), str(folder)) for config, folder in jobs]
    results = [None] * len(payload)
    bar = progress_bar(total=len(payload), desc=description, unit="run", disable=description is None)
    report = report or (lambda result: progress_lines.write("  " + _describe(result)))

    def done(index, result):
        results[index] = result
        bar.update(1)
        report(result)

    # Each chunk of seeds is one task of the pool (or of Ray), and reports each of its runs.
    pieces = chunks(jobs, workers)
    task, items = functools.partial(run_chunk_job, **options), [[payload[i] for i in piece] for piece in pieces]

    def done_chunk(index, results):
        for member, result in zip(pieces[index], results):
            done(member, result)

    if backend == "ray":
        _run_on_ray(items, workers, ray_address, done_chunk, options)
    elif workers <= 1 or len(items) <= 1:
        for index, item in enumerate(items):
            done_chunk(index, task(item))
    else:
        context = pool_context()
        lock = context.RLock()  # one lock for every worker's bar, so their lines do not tear
        tqdm.set_lock(lock)
        with context.Manager() as manager, concurrent.futures.ProcessPoolExecutor(
                max_workers=workers, mp_context=context, initializer=_init_worker, initargs=(lock,)) as pool:
            positions = manager.Queue()  # the terminal lines 1..workers, each held by one running chunk
            for line in range(1, workers + 1):
                positions.put(line)
            futures = {pool.submit(task, item, positions=positions): index for index, item in enumerate(items)}
            for future in concurrent.futures.as_completed(futures):
                done_chunk(futures[future], future.result())
    bar.close()
    return results


def connect_ray(workers=2, ray_address=None):
    """`ray.init` at --ray-address, else RAY_ADDRESS, else a local instance of `workers` CPUs."""
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: pip install 'pgmj[ray]'") from None
    address = ray_address or os.environ.get("RAY_ADDRESS")
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    return ray


def wait_for_dead_writers(folders, timeout: float = DEAD_WRITER_WAIT, poll: float = 0.5) -> list:
    """Waits until no process holds the lock of any of `folders` that has one, or `timeout` s; returns those still
    held. A folder never started has no lock file and is not touched."""
    from pgmj.training.files import RunLock

    held, deadline = [RunLock(folder) for folder in folders], time.monotonic() + timeout
    held = [lock for lock in held if lock.path.is_file()]
    while held:
        for lock in list(held):
            try:
                with lock:
                    held.remove(lock)
            except FileExistsError:
                pass
            except OSError:  # an unwritable folder, say: the run itself reports it in one sentence
                held.remove(lock)
        if not held or time.monotonic() >= deadline:
            break
        time.sleep(poll)
    return [lock.path.parent for lock in held]


def ray_chunk_job(payload, **options) -> list[dict]:
    """`run_chunk_job` as a Ray task: on a retry, the dead try's workers may still hold their folders' locks."""
    wait_for_dead_writers([folder for _, folder in payload])
    return run_chunk_job(payload, **options)


def _run_on_ray(items, workers, ray_address, done, options):
    ray = connect_ray(workers, ray_address)
    remote = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES, retry_exceptions=False)(ray_chunk_job)
    pending = {remote.remote(item, **{**options, "progress": False}): index for index, item in enumerate(items)}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            index = pending.pop(ref)
            try:
                results = ray.get(ref)
            except ray.exceptions.RayError as error:  # e.g. its worker or node died on every try
                error = RuntimeError(f"its Ray task failed ({type(error).__name__}; a task whose worker or node"
                                     f" dies is tried {RAY_TASK_RETRIES + 1} times)")
                results = [_failed(folder, error) for _, folder in items[index]]
            done(index, results)
