"""pgmj's dm_control domains, loaded by name as in `dm_control.suite`.

    env = pgmj.tasks.load("cartpole", "balance", task_kwargs={"random": 0})

Each domain is one module here (``cartpole.py``, ``f1tenth.py``) with a
``SUITE`` of task constructors beside its MJCF file in ``models/``
(`pgmj.tasks.models.model_path`). Importing this package is cheap (the
Gymnasium ids in ``gym_ids.py`` are registered from it on ``import pgmj``):
the domains, and with them dm_control and MuJoCo, are imported at the first
`load`, `parse_task` or ``ALL_TASKS``.
"""

import importlib
import importlib.util
import math
import numbers
from collections.abc import Mapping
from typing import Any

import dm_env  # the return type of `load`: light (under 1 ms after numpy), unlike dm_control and MuJoCo

from pgmj.tasks.models import model_path

__all__ = ["ALL_TASKS", "DOMAINS", "load", "model_path", "parse_task", "task_kwargs_argument"]

DOMAINS = ("cartpole", "f1tenth", "bicycle")
# modules that add tasks to a domain's SUITE, imported with it (`pgmj.tasks.race` imports the car's domain)
DOMAIN_EXTRAS = {"f1tenth": ("pgmj.tasks.race",)}


def _suite(domain: str):
    suite = importlib.import_module(f"pgmj.tasks.{domain}").SUITE
    for module in DOMAIN_EXTRAS.get(domain, ()):
        importlib.import_module(module)
    return suite


def _all_tasks():
    return tuple((domain, task) for domain in DOMAINS
                 if importlib.util.find_spec(f"pgmj.tasks.{domain}") is not None
                 for task in _suite(domain))


_ALL_TASKS = None


def all_tasks() -> tuple[tuple[str, str], ...]:
    """Every (domain, task) pair; the domains (dm_control, MuJoCo) are imported at the first call."""
    global _ALL_TASKS
    if _ALL_TASKS is None:
        _ALL_TASKS = _all_tasks()
    return _ALL_TASKS


def __getattr__(name):
    if name == "ALL_TASKS":  # lazy, so that importing pgmj.tasks (and pgmj.tasks.gym_ids) stays cheap
        return all_tasks()
    raise AttributeError(f"module 'pgmj.tasks' has no attribute {name!r}")


def task_kwargs_argument(text: str) -> dict:
    """``--task-kwargs`` (`pgmj train` and `pgmj video`): a task's keyword arguments as a JSON object, or
    argparse's one-sentence error."""
    import argparse
    import json

    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not JSON ({error.msg}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, e.g. '{{\"track\": \"ginkgo\"}}', got {text!r}")
    return value


def parse_task(name: str) -> tuple[str, str]:
    """``"cartpole/balance"`` -> ``("cartpole", "balance")``, checked against ALL_TASKS."""
    domain, _, task = name.partition("/")
    if not task:
        raise ValueError(f"a task is written DOMAIN/TASK, got {name!r}{_gym_id_hint(name)}; valid tasks: "
                         + ", ".join(f"{d}/{t}" for d, t in all_tasks()))
    _check(domain, task)
    return domain, task


def _gym_id_hint(name: str) -> str:
    """For a Gymnasium id given as a task: which task it is, and how ``pgmj train`` takes the id itself."""
    import gymnasium

    from pgmj.tasks.gym_ids import GYM_IDS, NORMALIZED_IDS

    raw = NORMALIZED_IDS.get(name, name)
    if raw in GYM_IDS:
        domain, task = GYM_IDS[raw][:2]
        return f"; {name} is the Gymnasium id of the task {domain}/{task} (pgmj train takes the id as gym:{name})"
    if name in gymnasium.registry:
        return f"; {name} is a Gymnasium id (pgmj train takes it as gym:{name})"
    return ""


def _check(domain: str, task: str):
    domains = sorted({d for d, _ in all_tasks()})
    if domain not in domains:
        raise ValueError(f"unknown domain {domain!r}{_gym_id_hint(f'{domain}/{task}')}; "
                         f"valid domains: {', '.join(domains)}")
    tasks = [t for d, t in all_tasks() if d == domain]
    if task not in tasks:
        raise ValueError(f"unknown task {task!r} in domain {domain!r}; valid tasks: {', '.join(tasks)}")


def load(domain: str, task: str, task_kwargs: Mapping[str, Any] | None = None,
         environment_kwargs: Mapping[str, Any] | None = None) -> dm_env.Environment:
    """Returns the `dm_control.rl.control.Environment` (a `dm_env.Environment`) for ``domain/task``.

    Args:
      domain: a domain name, e.g. ``"cartpole"``.
      task: a task of that domain, e.g. ``"balance"``.
      task_kwargs: keyword arguments of the task's constructor, e.g. ``random``
        (a seed or RandomState), ``time_limit`` and the task's own thresholds.
      environment_kwargs: keyword arguments of the Environment.
    Raises:
      ValueError: for an unknown domain or task (the message lists the valid ones), and for task_kwargs
        that the task does not take, of the wrong type, or a time_limit that is not a number of seconds of
        at least one control step (``inf``: no time limit).
    """
    _check(domain, task)
    if task_kwargs is not None and not isinstance(task_kwargs, dict):
        raise ValueError(f"task_kwargs is a mapping of keyword to value, got {task_kwargs!r}")
    if environment_kwargs is not None and not isinstance(environment_kwargs, dict):
        raise ValueError(f"environment_kwargs is a mapping of keyword to value, got {environment_kwargs!r}")
    task_kwargs = dict(task_kwargs or {})
    time_limit = task_kwargs.get("time_limit")
    if "time_limit" in task_kwargs and (isinstance(time_limit, bool) or not isinstance(time_limit, numbers.Real)
                                        or math.isnan(time_limit) or time_limit <= 0):
        raise ValueError(f"task_kwargs time_limit is a positive number of seconds (inf: no time limit, as "
                         f"dm_control's default), got {time_limit!r}")
    if environment_kwargs is not None:
        task_kwargs["environment_kwargs"] = environment_kwargs
    try:
        env = _suite(domain)[task](**task_kwargs)
    except TypeError as error:  # an unknown keyword, or a value of the wrong type
        raise ValueError(f"task_kwargs {sorted(task_kwargs)} do not fit {domain}/{task}: {error}") from None
    if time_limit is not None and time_limit < env.control_timestep():
        raise ValueError(f"task_kwargs time_limit {time_limit!r} s is shorter than one control step of "
                         f"{domain}/{task} ({env.control_timestep()!r} s)")
    return env
