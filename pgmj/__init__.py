"""pgmj: policy-gradient agents on MuJoCo models of the cart-pole and the F1TENTH car.

Importing pgmj registers the Gymnasium ids ``pgmj/...`` (`pgmj.tasks.gym_ids`: a dict
entry each, nothing is built) and does nothing else: no GL probe, no change to
``os.environ``, no MuJoCo, dm_control or torch. `load` and `ALL_TASKS` import
the dm_control domains on first use; the headless GL backend is chosen at the
first render (`pgmj.rendering.backend.ensure_gl_backend`).

Without ``import pgmj``, Gymnasium's module prefix loads the ids:
``gymnasium.make("pgmj:pgmj/CartPole-v1")``.
"""

from pgmj.tasks import gym_ids as envs

__version__ = "0.1.0"
__all__ = ["ALL_TASKS", "load", "envs", "__version__"]


def __getattr__(name):
    if name in ("ALL_TASKS", "load"):
        from pgmj import tasks

        return getattr(tasks, name)
    raise AttributeError(f"module 'pgmj' has no attribute {name!r}")
