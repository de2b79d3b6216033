"""Transfer from cart-pole to car: the lane task seen through a cart-pole policy's eyes.

The mapping is `pgmj.tasks.views.CartPoleView` (its table there; re-exported here, and the older run folders'
``env_wrapper`` strings ``pgmj.study.transfer:as_cartpole`` still load), with its signs, scales and the
sign-flipped negative control; this module declares the study's use of it.

The views and speeds are declared here before any run (`ZERO_SHOT`): both views at
2, 3 and 4 m/s, the negative control at 2 m/s; a seed keeps the lane when its mean
greedy return is at least `KEEP_LANE`.

Zero-shot: a policy trained on ``cartpole/balance`` acts on the view. Fine-tuning
trains from its weights on the view (``TrainConfig.init_from``); the scratch
baseline trains on the same view from random weights, so that both see the
same inputs and only the initial weights differ. Both run on the lane at
`pgmj.study.plan.TRANSFER_SPEED` through `pgmj.study.plan.TRANSFER_VIEW`
(4 m/s, identity: where scratch is slow enough for a head start to matter).
"""

from pgmj.tasks.views import (NEGATIVE_CONTROL, SCALES, WRAPPERS, CartPoleView, as_cartpole,  # noqa: F401
                              as_cartpole_unscaled, limits_scale, state_scale)
from pgmj.training.config import CRITERIA

VIEWS = ("limits", "identity")  # the two views reported side by side
ZERO_SHOT = ((2.0, VIEWS + (NEGATIVE_CONTROL,)), (3.0, VIEWS), (4.0, VIEWS))  # (lane speed m/s, views)
KEEP_LANE = CRITERIA["gym"][2]  # the gym criterion's 475 of 500: the lane kept


def evaluate(policy, task, episodes=10, seed=0, scale="limits", greedy=True, tyre=None, speed=None):
    """Returns of `policy` on ``task`` (e.g. "f1tenth/lane") seen through `CartPoleView`; a list.

    The episodes start from the task's generator seeded once with `seed`. `policy` acts by
    ``act(observation, greedy)`` (a `Policy`'s greedy action through its sampler, built once), on
    the flat float32 observation vector that training reads. `tyre` picks the car's tyre (None: the
    task's default, slip), `speed` the lane's (None: its default, 2 m/s)."""
    from pgmj.tasks import load, parse_task
    from pgmj.training.adapters import DmEnvironment
    from pgmj.training.evaluation import episode_return

    kwargs = {"random": seed, **({} if tyre is None else {"tyre": tyre}), **({} if speed is None else {"speed": speed})}
    env = DmEnvironment(CartPoleView(load(*parse_task(task), task_kwargs=kwargs), scale))

    def act(observation):
        return policy.act(observation, greedy=greedy)

    return [episode_return(env, act, None) for _ in range(episodes)]  # the task's generator, seeded once
