"""Gymnasium ids ``pgmj/...``: pgmj's own `gymnasium.Env` (`pgmj.tasks.gym_env.TaskEnv`) and vector env
(`pgmj.tasks.vector.TaskVectorEnv`) for each dm_control task.

Registered on ``import pgmj`` (cheap: gymnasium's registry gets one entry an
id; dm_control and MuJoCo are imported only when an env is made), or by
Gymnasium's module prefix without it: ``gymnasium.make("pgmj:pgmj/CartPole-v1")``.
Gymnasium ≥ 1.0 has no plugin entry points (its ``gymnasium.envs`` entry-point
loader was removed in 1.0), so there is no way to register on Gymnasium's own
import.

| id                            | task                         | max_episode_steps | reward threshold | render_fps |
|-------------------------------|------------------------------|-------------------|------------------|------------|
| pgmj/CartPole-v0              | cartpole/balance_v0          | 200               | 195              | 50         |
| pgmj/CartPole-v1              | cartpole/balance             | 500               | 475              | 50         |
| pgmj/CartPoleContinuous-v1    | cartpole/balance_continuous  | 500               | 475              | 50         |
| pgmj/CartPoleSwingup-v0       | cartpole/swingup             | 1000              | —                | 50         |
| pgmj/F1TenthDrive-v0          | f1tenth/drive                | 2000 (20 s)       | —                | 100        |
| pgmj/F1TenthLane-v0           | f1tenth/lane                 | 500               | 475              | 50         |
| pgmj/F1TenthLaneContinuous-v0 | f1tenth/lane_continuous      | 500               | 475              | 50         |
| pgmj/F1TenthRace-v0           | f1tenth/race                 | 3000 (60 s)       | —                | 50         |
| pgmj/BicycleLane-v0           | bicycle/lane                 | 500               | 475              | 50         |
| pgmj/BicycleLaneContinuous-v0 | bicycle/lane_continuous      | 500               | 475              | 50         |
| pgmj/BicycleRace-v0           | bicycle/race                 | 3000 (60 s)       | —                | 50         |

The entry points are strings, so ``spec.to_json()`` works. The episode length is
Gymnasium's TimeLimit (``max_episode_steps``, overridable in ``make``: it
lengthens or shortens the episode, since the task itself has no time limit under
Gymnasium); a task's termination is ``terminated``. The observation is the
task's single observation array (e.g. ``state``) when it has one, and a Dict
otherwise (``F1TenthDrive``: pose, speed, steer). ``seed`` in ``reset`` reseeds
the task's RandomState. A task with ``step_info()`` (the race: laps, lap times,
progress) adds it to every reset's and step's info.

Each Box id has a variant with a float32 action in [-1, 1] (`NORMALIZED_IDS`, e.g.
``pgmj/F1TenthRaceNormalized-v0``: `NormalizedAction` maps u to the raw bounds, centre + u·half range), the
action space SB3's ``check_env`` asks for. On any id, an action within one float32 ulp of a bound is the bound.

A batch of environments, the fast way: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` (`pgmj.tasks.vector.TaskVectorEnv`, the
default mode of every id: N MuJoCo datas stepped together with the task's rules batched where the task has batched
rules, else N of its environments; ``reset(seed=[...])`` seeds each env, ``tracks=[...]`` gives each race env its
track); ``"sync"`` and ``"async"`` give Gymnasium's SyncVectorEnv and AsyncVectorEnv of `TaskEnv`, for every id. A dm_env user gets a batch by
``[pgmj.load(domain, task, task_kwargs={"random": seed}) for seed in seeds]``.
"""

import gymnasium
import numpy as np

# id -> (domain, task, max_episode_steps, reward_threshold)
GYM_IDS = {
    "pgmj/CartPole-v0": ("cartpole", "balance_v0", 200, 195.0),
    "pgmj/CartPole-v1": ("cartpole", "balance", 500, 475.0),
    "pgmj/CartPoleContinuous-v1": ("cartpole", "balance_continuous", 500, 475.0),
    "pgmj/CartPoleSwingup-v0": ("cartpole", "swingup", 1000, None),
    "pgmj/F1TenthDrive-v0": ("f1tenth", "drive", 2000, None),
    "pgmj/F1TenthLane-v0": ("f1tenth", "lane", 500, 475.0),
    "pgmj/F1TenthLaneContinuous-v0": ("f1tenth", "lane_continuous", 500, 475.0),
    "pgmj/F1TenthRace-v0": ("f1tenth", "race", 3000, None),
    "pgmj/BicycleLane-v0": ("bicycle", "lane", 500, 475.0),
    "pgmj/BicycleLaneContinuous-v0": ("bicycle", "lane_continuous", 500, 475.0),
    "pgmj/BicycleRace-v0": ("bicycle", "race", 3000, None),
}
# every id has the native vector env (`pgmj.tasks.vector.TaskVectorEnv`): make_vec's default mode
VECTOR_IDS = tuple(GYM_IDS)
# the ids with a Box action, each with a variant whose action is a float32 in [-1, 1] (`NormalizedAction` as the
# spec's additional wrapper: what SB3's check_env asks for, and what a float32 policy's tanh(x) fills)
NORMALIZED_IDS = {f"{gym_id.rsplit('-v', 1)[0]}Normalized-v{gym_id.rsplit('-v', 1)[1]}": gym_id for gym_id in (
    "pgmj/CartPoleContinuous-v1", "pgmj/CartPoleSwingup-v0", "pgmj/F1TenthDrive-v0",
    "pgmj/F1TenthLaneContinuous-v0", "pgmj/F1TenthRace-v0", "pgmj/BicycleLaneContinuous-v0", "pgmj/BicycleRace-v0")}
NORMALIZED_ACTION = "pgmj.tasks.gym_ids:NormalizedAction"
ENTRY_POINT = "pgmj.tasks.gym_env:TaskEnv"
VECTOR_ENTRY_POINT = "pgmj.tasks.vector:TaskVectorEnv"


def register_all():
    for gym_id, (domain, task, max_steps, threshold) in GYM_IDS.items():
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=gym_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT if gym_id in VECTOR_IDS else None,
            kwargs={"domain": domain, "task": task},
            max_episode_steps=max_steps,
            reward_threshold=threshold,
            disable_env_checker=True,  # check_env is run in the tests instead
            order_enforce=True,
        )
    register_normalized()


class NormalizedAction(gymnasium.ActionWrapper, gymnasium.utils.RecordConstructorArgs):
    """A Box-action env's action as float32 in [-1, 1]: u ↦ centre + u·half_range of the env's bounds (float64; at
    symmetric bounds ±1 is ±high exactly). An action outside [-1, 1] is a ValueError in one sentence."""

    def __init__(self, env: gymnasium.Env):
        gymnasium.utils.RecordConstructorArgs.__init__(self)
        gymnasium.ActionWrapper.__init__(self, env)
        space = env.action_space
        if not isinstance(space, gymnasium.spaces.Box):
            raise ValueError(f"NormalizedAction needs a Box action space, got {space}")
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        self._centre, self._half_range = (high + low) / 2, (high - low) / 2
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, space.shape, np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        unit = np.asarray(action, dtype=np.float64)
        if unit.shape != self._centre.shape or not np.all(np.abs(unit) <= 1.0):
            raise ValueError(f"action must be {self._centre.shape} values in [-1, 1], got {unit.tolist()}")
        return self._centre + unit * self._half_range


def register_normalized() -> None:
    """The `NORMALIZED_IDS`: each its Box id's spec with `NormalizedAction` added (no vector entry point:
    Gymnasium's make_vec refuses one beside additional wrappers, and steps these as ``"sync"``)."""
    from gymnasium.envs.registration import WrapperSpec

    rescale = WrapperSpec("NormalizedAction", NORMALIZED_ACTION, {})
    for gym_id, raw_id in NORMALIZED_IDS.items():
        if gym_id in gymnasium.registry:
            continue
        domain, task, max_steps, threshold = GYM_IDS[raw_id]
        gymnasium.register(id=gym_id, entry_point=ENTRY_POINT, kwargs={"domain": domain, "task": task},
                           max_episode_steps=max_steps, reward_threshold=threshold, disable_env_checker=True,
                           order_enforce=True, additional_wrappers=(rescale,))


register_all()
