"""Gymnasium ids ``pgmj/...``, made from the dm_control tasks with Shimmy.

Registered on ``import pgmj`` (cheap: gymnasium's registry gets one entry an
id; dm_control and MuJoCo are imported only when an env is made), or by
Gymnasium's module prefix without it: ``gymnasium.make("pgmj:pgmj/CartPole-v1")``.
Gymnasium ≥ 1.0 has no plugin entry points (its ``gymnasium.envs`` entry-point
loader was removed in 1.0), so there is no way to register on Gymnasium's own
import.


| id                            | task                         | max steps | reward threshold |
|-------------------------------|------------------------------|-----------|------------------|
| pgmj/CartPole-v0              | cartpole/balance_v0          | 200       | 195              |
| pgmj/CartPole-v1              | cartpole/balance             | 500       | 475              |
| pgmj/CartPoleContinuous-v1    | cartpole/balance_continuous  | 500       | 475              |
| pgmj/CartPoleSwingup-v0       | cartpole/swingup             | 1000      | —                |
| pgmj/F1TenthDrive-v0          | f1tenth/drive                | task's    | —                |
| pgmj/F1TenthLane-v0           | f1tenth/lane                 | 500       | 475              |
| pgmj/F1TenthLaneContinuous-v0 | f1tenth/lane_continuous      | 500       | 475              |
| pgmj/F1TenthRace-v0           | f1tenth/race                 | task's    | —                |
| pgmj/BicycleLane-v0           | bicycle/lane                 | 500       | 475              |
| pgmj/BicycleLaneContinuous-v0 | bicycle/lane_continuous      | 500       | 475              |
| pgmj/BicycleRace-v0           | bicycle/race                 | task's    | —                |

A task with ``step_info()`` (the race: laps, lap times, progress) adds it to every info (`TaskInfo`).

The observation is the task's single observation array (e.g. ``state``) when
the task has one, and a Dict otherwise (``F1TenthDrive``: pose, speed, steer).
Shimmy's adapter maps dm_env's discount to Gymnasium's flags: a final step
with discount 0 is ``terminated``, with discount > 0 ``truncated``. The time
limit is the dm_control task's own, so no TimeLimit wrapper is added.
``seed`` in ``reset`` reseeds the task's RandomState (Shimmy).
"""

import gymnasium

# id -> (domain, task, max_episode_steps, reward_threshold)
GYM_IDS = {
    "pgmj/CartPole-v0": ("cartpole", "balance_v0", 200, 195.0),
    "pgmj/CartPole-v1": ("cartpole", "balance", 500, 475.0),
    "pgmj/CartPoleContinuous-v1": ("cartpole", "balance_continuous", 500, 475.0),
    "pgmj/CartPoleSwingup-v0": ("cartpole", "swingup", 1000, None),
    "pgmj/F1TenthDrive-v0": ("f1tenth", "drive", None, None),
    "pgmj/F1TenthLane-v0": ("f1tenth", "lane", 500, 475.0),
    "pgmj/F1TenthLaneContinuous-v0": ("f1tenth", "lane_continuous", 500, 475.0),
    "pgmj/F1TenthRace-v0": ("f1tenth", "race", None, None),
    "pgmj/BicycleLane-v0": ("bicycle", "lane", 500, 475.0),
    "pgmj/BicycleLaneContinuous-v0": ("bicycle", "lane_continuous", 500, 475.0),
    "pgmj/BicycleRace-v0": ("bicycle", "race", None, None),
}


def make_dm_env(domain: str, task: str, render_mode=None, render_kwargs=None, **task_kwargs):
    """Entry point: the Shimmy-wrapped dm_control task, flattened when it has one observation."""
    from gymnasium.wrappers import FlattenObservation
    from shimmy import DmControlCompatibilityV0

    from pgmj.tasks import load

    dm_env = load(domain, task, task_kwargs=task_kwargs)
    env = DmControlCompatibilityV0(dm_env, render_mode=render_mode, render_kwargs=render_kwargs)
    if len(dm_env.observation_spec()) == 1:
        env = FlattenObservation(env)
    if hasattr(dm_env.task, "step_info"):  # e.g. the race's laps and lap times
        env = TaskInfo(env, dm_env.task)
    return env


class TaskInfo(gymnasium.Wrapper):
    """Adds the dm_control task's ``step_info()`` (a dict) to each reset's and step's info."""

    def __init__(self, env, task):
        super().__init__(env)
        self._task = task

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        return observation, {**info, **self._task.step_info()}

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, {**info, **self._task.step_info()}


def register_all():
    for gym_id, (domain, task, max_steps, threshold) in GYM_IDS.items():
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=gym_id,
            entry_point=make_dm_env,
            kwargs={"domain": domain, "task": task},
            max_episode_steps=None,  # the dm_control task's time limit truncates
            reward_threshold=threshold,
            disable_env_checker=True,  # check_env is run in the tests instead
            order_enforce=True,
        )


register_all()
