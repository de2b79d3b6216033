"""Environment step rates: pgmj's public steps against the model's own limit, side by side in one process.

    python scripts/bench_env.py [--steps 20000] [--repeats 5] [--clock wall|cpu]

Each row steps random actions (the same sequence for every row of a model),
resets counted. The ratio column is against the model's own limit: its
`mujoco.mj_step` calls for one control step (the task's substeps) in a Python
loop, nothing else. Issue 23's goals: cart-pole (dm_env and Gymnasium id)
≥ 0.8× the limit, the lane ≥ 100× real time. The limit replays the controls that
the task applied on the same actions, from the same episode starts, so both
rows step the same trajectory. The bicycle rows (``bicycle/lane`` on the
kinematic, single-track and saturating single-track equations, `pgmj.tasks.bicycle`'s ks, st and stl) step the lane's
actions on the equations, against the same MuJoCo limit. The column "5e15184" holds the figures issue 23
measured before (idle machine); this script uses only the public API, so
running it with PYTHONPATH at an older checkout measures that code. Best of
--repeats runs, interleaved. On a shared machine ``--clock cpu`` (this
process's CPU time; every row is one thread) is steadier than the wall clock.
"""

import argparse
import os
import time

import pgmj.tasks.base  # noqa: F401  (first: it prepares the headless GL backend before dm_control is imported)

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import pgmj  # noqa: E402

BEFORE = {  # issue 23, measured at 5e15184 on an idle machine
    "pgmj.load('cartpole', 'balance').step": "—",
    "gymnasium.make('pgmj/CartPole-v1')": "9.4–10.7k/s",
    "Gymnasium's CartPole-v1 (analytic)": "46–55k/s",
    "mj_step limit cartpole": "34–38k/s",
    "pgmj.load('f1tenth', 'lane').step": "82× real time",
    "gymnasium.make('pgmj/F1TenthLane-v0')": "48× real time",
    # measured in this script (cpu clock, 8000 steps) with PYTHONPATH at dbefdf9, before the plain-float RK4
    "pgmj.load('bicycle', 'lane', model=ks).step": "dbefdf9: 1.1k/s",
    "pgmj.load('bicycle', 'lane', model=st).step": "dbefdf9: 0.50k/s",
}


def dm_run(env, actions):
    def run():
        env.reset()
        step = env.step
        for action in actions:
            if step(action).last():
                env.reset()
        return len(actions)
    return run


def gym_run(env, actions):
    def run():
        env.reset(seed=0)
        step = env.step
        for action in actions:
            _, _, terminated, truncated, _ = step(action)
            if terminated or truncated:
                env.reset()
        return len(actions)
    return run


def limit_run(domain, task, actions):
    """The model's own limit on the same trajectory: the dm_env is stepped once by `actions`, recording each
    step's controls and each episode's start state; the run replays them with only `mujoco.mj_step` (the
    task's substeps in one call) and `mj_setState` at each episode's start."""
    env = pgmj.load(domain, task, task_kwargs={"random": 0})
    model, data = env.physics.model.ptr, env.physics.data.ptr
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(model, spec)
    substeps = round(env.control_timestep() / model.opt.timestep)
    starts, controls = {}, np.empty((len(actions), model.nu))
    timestep = env.reset()
    for i, action in enumerate(actions):
        if timestep.first() or timestep.last():
            if timestep.last():
                env.reset()
            starts[i] = np.empty(size)
            mujoco.mj_getState(model, data, starts[i], spec)
        timestep = env.step(action)
        controls[i] = data.ctrl
    ctrl = data.ctrl

    def run():
        for i in range(len(actions)):
            start = starts.get(i)
            if start is not None:
                mujoco.mj_setState(model, data, start, spec)
            ctrl[:] = controls[i]
            mujoco.mj_step(model, data, substeps)
        return len(actions)
    return run, substeps


def shimmy_env(domain, task):
    """The id as 5e15184 made it: Shimmy's adapter and Gymnasium's FlattenObservation over `pgmj.load` (None
    without Shimmy, which pgmj no longer needs: pip install shimmy)."""
    try:
        from shimmy import DmControlCompatibilityV0
    except ImportError:
        return None
    return gymnasium.wrappers.FlattenObservation(DmControlCompatibilityV0(pgmj.load(domain, task)))


def best_rates(runs, repeats, clock=time.perf_counter):
    """Steps per second of each run, best of `repeats`, the runs interleaved so that a change in the machine's
    load falls on all of them alike."""
    best = [0.0] * len(runs)
    for _ in range(repeats):
        for k, run in enumerate(runs):
            start = clock()
            steps = run()
            best[k] = max(best[k], steps / (clock() - start))
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="cpu: this process's CPU time (every row runs in one thread), steadier on a shared machine")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    discrete = rng.integers(0, 2, size=args.steps).tolist()

    limit, substeps = limit_run("cartpole", "balance", discrete)
    cartpole = pgmj.load("cartpole", "balance", task_kwargs={"random": 0})
    pole = [(f"mj_step limit cartpole (x{substeps} a step)", limit),
            ("pgmj.load('cartpole', 'balance').step", dm_run(cartpole, discrete)),
            ("gymnasium.make('pgmj/CartPole-v1')", gym_run(gymnasium.make("pgmj/CartPole-v1"), discrete)),
            ("Gymnasium's CartPole-v1 (analytic)", gym_run(gymnasium.make("CartPole-v1"), discrete))]
    shimmy = shimmy_env("cartpole", "balance")
    if shimmy is not None:
        pole.insert(3, ("Shimmy over pgmj.load (5e15184's id layer)", gym_run(shimmy, discrete)))
    car_actions = discrete[:max(args.steps // 4, 1000)]
    limit, substeps = limit_run("f1tenth", "lane", car_actions)
    lane = pgmj.load("f1tenth", "lane", task_kwargs={"random": 0})
    car = [(f"mj_step limit lane (x{substeps} a step)", limit),
           ("pgmj.load('f1tenth', 'lane').step", dm_run(lane, car_actions)),
           ("gymnasium.make('pgmj/F1TenthLane-v0')", gym_run(gymnasium.make("pgmj/F1TenthLane-v0"), car_actions))]
    shimmy = shimmy_env("f1tenth", "lane")
    if shimmy is not None:
        car.append(("Shimmy over pgmj.load (5e15184's id layer)", gym_run(shimmy, car_actions)))
    for model in ("ks", "st", "stl"):  # the equations as the lane's physics (pgmj.tasks.bicycle), the same actions
        bicycle = pgmj.load("bicycle", "lane", task_kwargs={"model": model, "random": 0})
        car.append((f"pgmj.load('bicycle', 'lane', model={model}).step", dm_run(bicycle, car_actions)))
    rates = best_rates([run for _, run in pole + car], args.repeats,
                       time.process_time if args.clock == "cpu" else time.perf_counter)
    pole_rows = [(name, rate) for (name, _), rate in zip(pole, rates)]
    car_rows = [(name, rate) for (name, _), rate in zip(car, rates[len(pole):])]
    dt = lane.control_timestep()
    print(f"random actions, best of {args.repeats} ({args.clock} clock, load average {os.getloadavg()[0]:.1f}); "
          "ratio against the model's own mj_step limit (first row of each)\n")
    print(f"| {'environment':<44} | {'steps/s':>8} | {'× real time':>11} | {'ratio':>6} | {'5e15184 (issue 23)':<18} |")
    print(f"|{'-' * 46}|{'-' * 10}|{'-' * 13}|{'-' * 8}|{'-' * 20}|")
    for rows, control_dt in ((pole_rows, cartpole.control_timestep()), (car_rows, dt)):
        reference = rows[0][1]
        for name, rate in rows:
            before = BEFORE.get(name, BEFORE.get(name.split(" (x")[0], ""))
            print(f"| {name:<44} | {rate:8.0f} | {rate * control_dt:10.1f}× | {rate / reference:5.2f}× | {before:<18} |")


if __name__ == "__main__":
    main()
