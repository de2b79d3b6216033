"""Reference trajectories of every task's step, replayed by tests/test_trajectories.py, which holds today's step to
them within `tolerance` (the episode ends exactly), and holds two runs in one process to each other bit for bit.

Each domain has its own recording (`RECORDED_AT`, `fixture`):

| domain   | recorded at | why then                                                                          |
|----------|-------------|-----------------------------------------------------------------------------------|
| cartpole | 5e15184     | before the step was made the one fast path (issue 23)                             |
| f1tenth  | c802165     | the car as issue 29 left it (one motor through a torque-sensing centre split, the slip tyre's slide drag and trailing hinges in reverse, top speed 12 m/s); the cars of 5e15184 and a0e12d3 are kept for tests/test_car_validation.py and tests/test_car_racing.py, which show them failing where they were wrong |

A fixture (``tests/fixtures/trajectories_<commit>.npz``) is written by ``python tests/trajectories.py DOMAIN`` at
its commit. The models it was recorded on are copies in ``tests/fixtures/`` (`FIXTURE_MODELS`), loaded through
`fixture_models`, so that a later change to ``models/*.xml`` does not invalidate it; the car's parameter table
(`pgmj.reference.vehicle.F1TENTH`, which the task reads as well as the XML) is tied by its hash
(`vehicle_hash`): when it changes, the car's cases are skipped, saying so.

Why a tolerance and not the recorded bits: a fixture is recorded on one CPU, and numpy picks its kernels
(`numpy.show_runtime()`: X86_V3 is AVX2, X86_V4 and AVX512_ICL are AVX-512) by the CPU it runs on. Two conforming
kernels of one transcendental function (arctan2, cos, exp) may differ in the last bits: numpy holds each float64
kernel within 2 ulp of the true value (its own `test_umath_accuracy` tables), so two of them differ by at most
`KERNEL_ULPS` = 4 ulp. On an AVX-512 machine the car's ė_ψ came out up to 6e-14 away from the AVX2 recording, and
the swing-up's reward 1.4e-17 (numpy 2.4.6, MuJoCo unchanged); with `NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"`
the same machine gives the recorded bits. `tolerance` bounds what such differences can become:

    |Δ| ≤ KERNEL_ULPS · eps · (S · (1 + n · G) + R)

- S: the array's scale, max(1, max |recorded value|): an ulp is relative to it.
- n · G: a difference that enters the state at a step grows along the rest of the episode by at most G, the
  rollout's own amplification, measured by `growth` (a second rollout of the recorded actions with every episode's
  first velocities moved by h = 1e-9: max |Δ| / h); n steps (the longest episode) each add one. This is the
  Lyapunov term: 8.8e6 on balance (open-loop replay of an unstable pole over 4 s), below 1 on the car's lane.
- R: the reading's own condition, for a task on a track (`reading_condition`): its curvature κ is a heading
  difference over a sample spacing ds, so a heading's 4 ulp of π become 2 · 4 ulp · π / ds in κ, and v times that
  in ė_ψ = θ̇ − κ·ṡ: R = 2π · v / ds_min (times the cart-pole view's largest factor).
"""

import contextlib
import dataclasses
import hashlib
import math
import pathlib

import numpy as np

FIXTURES = pathlib.Path(__file__).resolve().parent / "fixtures"
RECORDED_AT = {"cartpole": "5e15184", "f1tenth": "c802165"}  # domain: the commit its trajectories were recorded at
FIXTURE_MODELS = {"cartpole.xml": "cartpole_5e15184.xml", "f1tenth.xml": "f1tenth_rigid_c802165.xml",
                  "f1tenth_slip.xml": "f1tenth_slip_c802165.xml"}
SEEDS = (3, 4, None, 5, 6, None)  # an episode's reset seed; None: the task's generator goes on
KERNEL_ULPS = 4  # two float64 kernels of one function, each within 2 ulp of the true value (numpy's accuracy tables)
EPS = float(np.finfo(np.float64).eps)
KICK = 1e-9  # `growth`'s velocity perturbation: far above rounding, far below the dynamics' nonlinear scale
FLOAT_KEYS = ("observations", "rewards")  # compared within `tolerance`; every other array exactly

# name: (domain, task, task_kwargs, view scale or None)
DM_CASES = {
    "balance": ("cartpole", "balance", {"time_limit": 1.0}, None),
    "balance_500": ("cartpole", "balance", {}, None),
    "balance_continuous": ("cartpole", "balance_continuous", {"time_limit": 1.0}, None),
    "swingup": ("cartpole", "swingup", {"time_limit": 1.0}, None),
    "lane slip": ("f1tenth", "lane", {"time_limit": 2.0}, None),
    "lane_continuous rigid": ("f1tenth", "lane_continuous", {"time_limit": 2.0, "tyre": "rigid"}, None),
    "lane as cart-pole": ("f1tenth", "lane", {"time_limit": 2.0}, "limits"),
    "lane_continuous as cart-pole": ("f1tenth", "lane_continuous", {"time_limit": 2.0}, "identity"),
    "drive slip": ("f1tenth", "drive", {"time_limit": 0.3}, None),
}
# name: (Gymnasium id, make kwargs)
GYM_CASES = {
    "gym CartPole-v1": ("pgmj/CartPole-v1", {}),
    "gym CartPoleContinuous-v1": ("pgmj/CartPoleContinuous-v1", {}),
    "gym F1TenthLane-v0": ("pgmj/F1TenthLane-v0", {}),
}


def fixture(domain: str) -> pathlib.Path:
    """The recording of `domain`'s cases (`RECORDED_AT`)."""
    return FIXTURES / f"trajectories_{RECORDED_AT[domain]}.npz"


def gym_domain(gym_id: str) -> str:
    return "f1tenth" if "F1Tenth" in gym_id else "cartpole"


def vehicle_hash() -> str:
    from pgmj.reference import vehicle

    return hashlib.sha256(repr(dataclasses.astuple(vehicle.F1TENTH)).encode()).hexdigest()[:16]


@contextlib.contextmanager
def fixture_models():
    """The tasks load the fixture's copies of the MJCF files while this is entered."""
    from pgmj.tasks import cartpole, f1tenth, models

    def model_path(name):
        return FIXTURES / FIXTURE_MODELS[name] if name in FIXTURE_MODELS else models.model_path(name)

    saved = cartpole.model_path, f1tenth.model_path
    cartpole.model_path = f1tenth.model_path = model_path
    try:
        yield
    finally:
        cartpole.model_path, f1tenth.model_path = saved


def flat(observation) -> np.ndarray:
    """A dm_env observation (a mapping) or a Gymnasium one as one float64 vector, in key order."""
    if isinstance(observation, dict):
        return np.concatenate([np.asarray(v, np.float64).ravel() for v in observation.values()])
    return np.asarray(observation, np.float64).ravel()


def policy(spec_kind, bound, sign, seed=1):
    """Actions that mostly hold (episodes even) or mostly lose (odd) the task, one random step in five, so that
    episodes end both ways: as in tests/test_lanes.py at 5e15184."""
    rng = np.random.default_rng(seed)

    def act(observation, episode):
        hold = episode % 2 == 0
        push = (float(np.sum(observation)) > 0 if hold else False) if rng.random() < 0.8 else rng.random() < 0.5
        if spec_kind == "discrete":
            return int(push)
        if spec_kind == "drive":
            return np.array([rng.uniform(-3, 3), rng.uniform(-bound, bound)])
        return np.array([sign * bound * rng.uniform(0.2, 1.0) * (1 if push else -1)])
    return act


def dm_environment(name):
    from pgmj.study.transfer import CartPoleView
    from pgmj.tasks import load

    domain, task, kwargs, scale = DM_CASES[name]
    env = load(domain, task, task_kwargs={"random": 0, **kwargs})
    return env if scale is None else CartPoleView(env, scale)


def spec_kind(spec):
    if hasattr(spec, "num_values"):
        return "discrete", None
    return ("drive" if spec.shape == (2,) else "bounded"), float(np.asarray(spec.maximum).ravel()[-1])


def run_dm(env, choose, seeds=SEEDS):
    """Every step of len(seeds) episodes: (actions, observations, rewards, discounts, step types); `choose(obs, episode,
    t)` gives the action (recorded or from `policy`)."""
    actions, observations, rewards, discounts, kinds = [], [], [], [], []
    t = 0
    for episode, seed in enumerate(seeds):
        if seed is not None:
            env.task.random.seed(seed)
        timestep = env.reset()
        while True:
            observations.append(flat(timestep.observation))
            rewards.append(np.nan if timestep.reward is None else timestep.reward)
            discounts.append(np.nan if timestep.discount is None else timestep.discount)
            kinds.append(int(timestep.step_type))
            if timestep.last():
                break
            action = choose(observations[-1], episode, t)
            actions.append(np.asarray(action, np.float64).ravel())
            timestep = env.step(action)
            t += 1
    return {"actions": np.array(actions), "observations": np.array(observations), "rewards": np.array(rewards),
            "discounts": np.array(discounts), "kinds": np.array(kinds)}


def run_gym(env, choose, seeds=(3, 4)):
    """Every step of len(seeds) episodes of a Gymnasium env: (actions, observations, rewards, terminated, truncated)."""
    actions, observations, rewards, terminated, truncated = [], [], [], [], []
    t = 0
    for episode, seed in enumerate(seeds):
        observation, _ = env.reset(seed=seed)
        observations.append(flat(observation))
        rewards.append(np.nan), terminated.append(False), truncated.append(False)
        done = False
        while not done:
            action = choose(observations[-1], episode, t)
            actions.append(np.asarray(action, np.float64).ravel())
            observation, reward, term, trunc, _ = env.step(action)
            observations.append(flat(observation))
            rewards.append(reward), terminated.append(term), truncated.append(trunc)
            done, t = term or trunc, t + 1
    return {"actions": np.array(actions), "observations": np.array(observations), "rewards": np.array(rewards),
            "terminated": np.array(terminated), "truncated": np.array(truncated)}


def kicked(choose, physics):
    """`choose`, moving the velocities by `KICK` before each episode's first step (`growth`'s twin rollout)."""
    kicked_episodes = set()

    def choose_kicked(observation, episode, t):
        if episode not in kicked_episodes:
            kicked_episodes.add(episode)
            physics().data.qvel[:] += KICK
        return choose(observation, episode, t)
    return choose_kicked


def growth(reference, twin) -> float:
    """G: max |twin − reference| / KICK over the float arrays, the twin being `kicked`; infinite when the kick changed
    an episode's length (then no rounding-level bound holds, and the comparison is exact)."""
    worst = 0.0
    for key in FLOAT_KEYS:
        if twin[key].shape != reference[key].shape:
            return math.inf
        worst = max(worst, float(np.nanmax(np.abs(twin[key] - reference[key]), initial=0.0)))
    return worst / KICK


def longest_episode(rewards) -> int:
    """n: the most steps an episode of the recording took (an episode's first entry has no reward: NaN)."""
    starts = np.flatnonzero(np.isnan(rewards))
    return int(np.max(np.diff(np.append(starts, len(rewards))))) - 1


def reading_condition(env) -> float:
    """R (module doc): 2π · v / ds_min for a task on a track, scaled by a cart-pole view's largest factor; else 0."""
    task = env.task
    track, speed = getattr(task, "track", None), getattr(task, "speed", None)
    if track is None or speed is None:
        return 0.0
    factor = float(np.max(np.abs(env.view_state(np.ones(4))))) if hasattr(env, "view_state") else 1.0
    return 2 * math.pi * float(speed) / float(np.min(track.seg_length)) * factor


def tolerance(recorded, steps: int, amplification: float, reading: float = 0.0) -> float:
    """KERNEL_ULPS · eps · (S · (1 + n · G) + R): the module doc's bound on `recorded`'s difference."""
    scale = max(1.0, float(np.nanmax(np.abs(recorded), initial=0.0)))
    return KERNEL_ULPS * EPS * (scale * (1 + steps * amplification) + reading)


def recorded_choice(actions, discrete):
    def choose(observation, episode, t):
        return int(actions[t][0]) if discrete else actions[t].copy()
    return choose


def record(domain: str):
    """Records `domain`'s cases (dm_env and Gymnasium) into its fixture, on the fixture's models."""
    import gymnasium

    import pgmj  # noqa: F401  (registers the ids)

    arrays = {"vehicle_hash": np.array(vehicle_hash())}
    with fixture_models():
        for name, (case_domain, *_rest) in DM_CASES.items():
            if case_domain != domain:
                continue
            env = dm_environment(name)
            kind, bound = spec_kind(env.action_spec())
            act = policy(kind, bound, -1.0 if domain == "f1tenth" and DM_CASES[name][3] is None else 1.0)
            result = run_dm(env, lambda obs, episode, t: act(obs, episode))
            arrays.update({f"{name}/{key}": value for key, value in result.items()})
            print(f"{name}: {len(result['actions'])} steps, ends {result['discounts'][result['kinds'] == 2].tolist()}")
        for name, (gym_id, kwargs) in GYM_CASES.items():
            if gym_domain(gym_id) != domain:
                continue
            env = gymnasium.make(gym_id, **kwargs)
            space = env.action_space
            kind = "discrete" if isinstance(space, gymnasium.spaces.Discrete) else "bounded"
            bound = None if kind == "discrete" else float(space.high[0])
            act = policy(kind, bound, -1.0 if domain == "f1tenth" else 1.0)
            result = run_gym(env, lambda obs, episode, t: act(obs, episode))
            arrays.update({f"{name}/{key}": value for key, value in result.items()})
            print(f"{name}: {len(result['actions'])} steps, {int(result['terminated'].sum())} terminated, "
                  f"{int(result['truncated'].sum())} truncated")
    np.savez_compressed(fixture(domain), **arrays)


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 2 or sys.argv[1] not in RECORDED_AT:
        sys.exit(f"usage: python tests/trajectories.py {{{'|'.join(RECORDED_AT)}}}")
    record(sys.argv[1])
