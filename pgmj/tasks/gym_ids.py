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

A batch of environments, the fast way: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` (`pgmj.tasks.vector.TaskVectorEnv`, the
default mode of every id: N MuJoCo datas stepped together with the task's rules batched where the task has batched
rules, else N of its environments; ``reset(seed=[...])`` seeds each env, ``tracks=[...]`` gives each race env its
track); ``"sync"`` and ``"async"`` give Gymnasium's SyncVectorEnv and AsyncVectorEnv of `TaskEnv`, for every id. A dm_env user gets a batch by
``[pgmj.load(domain, task, task_kwargs={"random": seed}) for seed in seeds]``.
"""

import gymnasium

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


register_all()
