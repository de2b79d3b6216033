"""pgmj's dm_control domains, loaded by name as in `dm_control.suite`.

    env = pgmj.tasks.load("cartpole", "balance", task_kwargs={"random": 0})

Each domain is one module here (``cartpole.py``, ``f1tenth.py``) with a
``SUITE`` of task constructors beside its MJCF file in ``models/``.
"""

import importlib
import importlib.resources
import importlib.util
import pathlib

from pgmj import gl_backend

gl_backend.prefer_headless()  # before any domain imports dm_control, which reads MUJOCO_GL once (no probe)

DOMAINS = ("cartpole", "f1tenth")


def model_path(filename: str) -> pathlib.Path:
    """Path of an MJCF file shipped in ``models/`` (editable install or wheel)."""
    path = importlib.resources.files("pgmj") / "models" / filename
    if not path.is_file():
        raise FileNotFoundError(f"model file {filename!r} is missing from the pgmj installation ({path})")
    return pathlib.Path(str(path))


def _suite(domain: str):
    return importlib.import_module(f"pgmj.tasks.{domain}").SUITE


def _all_tasks():
    return tuple((domain, task) for domain in DOMAINS
                 if importlib.util.find_spec(f"pgmj.tasks.{domain}") is not None
                 for task in _suite(domain))


ALL_TASKS = _all_tasks()


def parse_task(name: str) -> tuple[str, str]:
    """``"cartpole/balance"`` -> ``("cartpole", "balance")``, checked against ALL_TASKS."""
    domain, _, task = name.partition("/")
    if not task:
        raise ValueError(f"a task is written DOMAIN/TASK, got {name!r}; valid tasks: "
                         + ", ".join(f"{d}/{t}" for d, t in ALL_TASKS))
    _check(domain, task)
    return domain, task


def _check(domain: str, task: str):
    domains = sorted({d for d, _ in ALL_TASKS})
    if domain not in domains:
        raise ValueError(f"unknown domain {domain!r}; valid domains: {', '.join(domains)}")
    tasks = [t for d, t in ALL_TASKS if d == domain]
    if task not in tasks:
        raise ValueError(f"unknown task {task!r} in domain {domain!r}; valid tasks: {', '.join(tasks)}")


def load(domain: str, task: str, task_kwargs=None, environment_kwargs=None):
    """Returns the `dm_control.rl.control.Environment` for ``domain/task``.

    Args:
      domain: a domain name, e.g. ``"cartpole"``.
      task: a task of that domain, e.g. ``"balance"``.
      task_kwargs: keyword arguments of the task's constructor, e.g. ``random``
        (a seed or RandomState), ``time_limit`` and the task's own thresholds.
      environment_kwargs: keyword arguments of the Environment.
    Raises:
      ValueError: for an unknown domain or task (the message lists the valid ones).
    """
    _check(domain, task)
    task_kwargs = dict(task_kwargs or {})
    if environment_kwargs is not None:
        task_kwargs["environment_kwargs"] = environment_kwargs
    return _suite(domain)[task](**task_kwargs)
