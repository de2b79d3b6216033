"""Vector env step rates: pgmj's native TaskVectorEnv against Gymnasium's SyncVectorEnv, with the physics' own
ceiling beside them, in one process.

    python scripts/bench_vector.py [--ids pgmj/CartPole-v1] [--envs 1 8 64 256 1024] [--seconds 1.0]

Rows, per id and N (env steps per second, random actions for the envs, autoresets counted):

| column         | what                                                                                       |
|----------------|--------------------------------------------------------------------------------------------|
| sync           | ``gymnasium.make_vec(id, N, vectorization_mode="sync")`` (N `TaskEnv`s, one Python step each) |
| native         | ``make_vec(id, N, vectorization_mode="vector_entry_point")`` (`pgmj.tasks.vector`), all CPUs |
| native 1 thread | the same, stepped in the calling thread                                                   |
| C loop ×1, ×2  | the ceiling: `mujoco.rollout` of the same N states for the task's substeps, 1 and 2 threads, nothing else (`rollout_ceiling`) |

Issue 23's goal: native ≥ 5× sync at N = 64 on the cart-pole and the lane. Best of --repeats, interleaved.
"""

import argparse
import os
import time

import pgmj.tasks.base  # noqa: F401  (first: it prepares the headless GL backend before dm_control is imported)

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout  # noqa: E402

import pgmj  # noqa: E402
from pgmj.tasks.gym_ids import GYM_IDS  # noqa: E402


def vector_run(envs, seconds):
    envs.reset(seed=0)
    envs.action_space.seed(0)
    actions = [envs.action_space.sample() for _ in range(64)]

    def run():
        steps, start, k = 0, time.perf_counter(), 0
        while time.perf_counter() - start < seconds:
            envs.step(actions[k % 64])
            steps, k = steps + envs.num_envs, k + 1
        return steps / (time.perf_counter() - start)
    return run


def rollout_ceiling(domain, task, num_envs, threads):
    """`mujoco.rollout` of `num_envs` copies of the task's start state, the task's substeps a call, each with the
    start's own controls (the car's servo references: random ones drive its servos unstable), `threads` threads:
    ``run(seconds)`` gives (env steps per wall s, per CPU s). The physics' ceiling that bench_vector and
    bench_throughput set the envs and the training beside."""
    env = pgmj.load(domain, task, task_kwargs={"random": 0})
    env.reset()
    model, data = env.physics.model.ptr, env.physics.data.ptr
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((num_envs, mujoco.mj_stateSize(model, spec)))
    for i in range(num_envs):
        mujoco.mj_getState(model, data, state[i], spec)
    substeps = env.n_sub_steps
    env.step(np.zeros(env.action_spec().shape) if env.action_spec().shape else 0)
    control = np.broadcast_to(np.array(data.ctrl), (num_envs, substeps, model.nu)).copy()
    out = np.empty((num_envs, substeps, state.shape[1]))
    pool = rollout.Rollout(nthread=threads if threads > 1 else 0)
    datas = [mujoco.MjData(model) for _ in range(max(threads, 1))]
    models = [model] * num_envs

    def run(seconds):
        nonlocal state
        steps, start, cpu = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - start < seconds:
            pool.rollout(models, datas, state, control, nstep=substeps, state=out, skip_checks=True)
            state = np.ascontiguousarray(out[:, -1])
            steps += num_envs
        return steps / (time.perf_counter() - start), steps / (time.process_time() - cpu)
    return run, pool


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ids", nargs="+", default=["pgmj/CartPole-v1", "pgmj/F1TenthLane-v0"])
    parser.add_argument("--envs", nargs="+", type=int, default=[1, 8, 64, 256, 1024])
    parser.add_argument("--seconds", type=float, default=1.0, help="per measurement")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--sync-max", type=int, default=1024,
                        help="no sync column above this N (N car models take a while to build)")
    args = parser.parse_args()
    cpus = len(os.sched_getaffinity(0))
    print(f"env steps per second, best of {args.repeats} runs of {args.seconds} s, interleaved; {cpus} CPUs, "
          f"load average {os.getloadavg()[0]:.1f}\n")
    print(f"| {'id':<22} | {'N':>5} | {'sync':>8} | {'native':>8} | {'native 1 thread':>15} | {'C loop ×1':>9} | "
          f"{'C loop ×2':>9} | {'native / sync':>13} | {'native / C ×2':>13} |")
    print(f"|{'-' * 24}|{'-' * 7}|{'-' * 10}|{'-' * 10}|{'-' * 17}|{'-' * 11}|{'-' * 11}|{'-' * 15}|{'-' * 15}|")
    for gym_id in args.ids:
        native_ok = gymnasium.spec(gym_id).vector_entry_point is not None
        for n in args.envs:
            runs, closers = {}, []
            if n <= args.sync_max:
                sync = gymnasium.make_vec(gym_id, num_envs=n, vectorization_mode="sync")
                runs["sync"] = vector_run(sync, args.seconds)
                closers.append(sync)
            if native_ok:
                for name, threads in (("native", None), ("native 1 thread", 1)):
                    envs = gymnasium.make_vec(gym_id, num_envs=n, vectorization_mode="vector_entry_point",
                                              vector_kwargs={}, threads=threads)
                    runs[name] = vector_run(envs, args.seconds)
                    closers.append(envs)
            for threads in (1, 2):
                ceiling, pool = rollout_ceiling(*GYM_IDS[gym_id][:2], n, threads)
                runs[f"C loop ×{threads}"] = lambda ceiling=ceiling: ceiling(args.seconds)[0]
            best = {name: 0.0 for name in runs}
            for _ in range(args.repeats):
                for name, run in runs.items():
                    best[name] = max(best[name], run())
            for env in closers:
                env.close()
            cell = lambda name: f"{best[name]:8.0f}" if name in best else f"{'—':>8}"
            ratio = lambda a, b: f"{best[a] / best[b]:12.2f}×" if a in best and b in best else f"{'—':>13}"
            print(f"| {gym_id:<22} | {n:>5} | {cell('sync')} | {cell('native')} | {cell('native 1 thread'):>15} | "
                  f"{cell('C loop ×1'):>9} | {cell('C loop ×2'):>9} | {ratio('native', 'sync')} | "
                  f"{ratio('native', 'C loop ×2')} |", flush=True)


if __name__ == "__main__":
    main()
