"""Car speed: the f1tenth tasks against real time, and the bicycle models on a batch.

    python scripts/bench_car.py [--steps 20000] [--batch 1024] [--horizon 500] [--repeats 3]

Single process, single thread (the machine's other cores are not used). Each
row gives a rate and its ratio to the goal measured against in the same run:

- ``f1tenth/drive`` control steps/s at 100 Hz, random actions held 0.5 s, and
  a new random action every step (the contact solver works harder then);
  real-time factor = steps/s × 0.01 s (goal ≥ 30×, f1tenth_gym's claim).
  The reference row replays the task's recorded controls through raw
  ``mujoco.mj_step`` on the same model (models/f1tenth_slip.xml): the physics alone.
- the lane tasks (50 Hz) with the bang-bang feedback of the tests, on the slip car (the
  default) and on the rigid car, in the same run: the slip car's real-time factor on
  ``lane`` against the rigid car's (issue 13's goal ≥ 0.8).
- the lane before and after issue 21 (the car at the limit), in this process and in CPU time (this
  machine is shared): `lane` on today's slip model against the one kept from before it
  (tests/fixtures/f1tenth_slip_5e15184.xml, which has no load-following tyre), through the
  public step, the one every caller uses (the lockstep lanes' private step is gone). Goal: ≥ 1.0. And against
  the model from before issue 29 (tests/fixtures/f1tenth_slip_a0e12d3.xml: no drive split, no slide drag).
- the kinematic bicycle on a batch of states: state-steps/s (goal ≥ 1e6), and
  the single-track model on the same batch.
Best of --repeats.
"""

import argparse
import pathlib
import time

import pgmj  # noqa: F401  (chooses the GL backend before dm_control is imported)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pgmj.reference import bicycle  # noqa: E402
from pgmj.reference import vehicle
from pgmj.tasks import f1tenth, load  # noqa: E402
from pgmj.tasks.models import model_path  # noqa: E402
from pgmj.tasks import base as pgmj_base  # noqa: E402
from pgmj.tasks.paint import track_meshes  # noqa: E402

BEFORE_LIMIT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "f1tenth_slip_5e15184.xml"
BEFORE_RACING = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "f1tenth_slip_a0e12d3.xml"

DRIVE_DT = f1tenth.DRIVE_CONTROL_TIMESTEP


def best_of(repeats, fn):
    return min(fn() for _ in range(repeats))


def drive_seconds(steps, actions, hold=50):
    env = load("f1tenth", "drive", task_kwargs={"time_limit": 60.0})
    env.reset()
    start = time.perf_counter()
    for i in range(steps):
        if env.step(actions[i // hold % len(actions)]).last():
            env.reset()
    return time.perf_counter() - start


def raw_seconds(steps, actions):
    """The physics alone: the controls that the drive task wrote, recorded and replayed
    through one ctrl write and mj_step per control step (same trajectory, no Python task)."""
    env = load("f1tenth", "drive", task_kwargs={"time_limit": 60.0})
    env.reset()
    ctrl = []
    for i in range(steps):
        env.step(actions[i // 50 % len(actions)])
        ctrl.append(env.physics.data.ctrl.copy())
    model = mujoco.MjModel.from_xml_path(str(model_path(vehicle.model_filename(f1tenth.DEFAULT_TYRE))))
    data = mujoco.MjData(model)
    substeps = round(DRIVE_DT / model.opt.timestep)
    env.reset()
    data.qpos[:], data.qvel[:] = env.physics.data.qpos, env.physics.data.qvel
    start = time.perf_counter()
    for i in range(steps):
        data.ctrl[:] = ctrl[i]
        mujoco.mj_step(model, data, substeps)
    return time.perf_counter() - start


def lane_seconds(task, steps, tyre=f1tenth.DEFAULT_TYRE):
    env = load("f1tenth", task, task_kwargs={"random": 0, "tyre": tyre})
    ts = env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        e_y, e_y_dot, e_psi, e_psi_dot = ts.observation["state"]
        u = 0.5 * e_y + 0.3 * e_y_dot + 1.0 * e_psi + 0.1 * e_psi_dot
        ts = env.step(int(u > 0) if task == "lane" else [float(np.clip(-u, -0.4189, 0.4189))])
        if ts.last():
            ts = env.reset()
    return time.perf_counter() - start


def lane_on(xml):
    """`lane` (slip tyre) on the MJCF text `xml` with the track's paint, as `f1tenth.lane` builds it."""
    task = f1tenth.Lane(random=0)
    assets, geoms = track_meshes(task.track)
    xml = xml.replace("  </asset>", assets + "\n  </asset>", 1).replace('    <body name="chassis"',
                                                                         geoms + '\n    <body name="chassis"', 1)
    return pgmj_base.Environment(f1tenth.Physics.from_xml_string(xml), task, time_limit=10.0,
                                 control_timestep=task.control_timestep)


def lane_cpu_seconds(env, steps):
    """CPU seconds for `steps` public lane steps with the tests' bang-bang feedback."""
    state = env.reset().observation["state"]
    start = time.process_time()
    for _ in range(steps):
        e_y, e_y_dot, e_psi, e_psi_dot = state
        ts = env.step(int(0.5 * e_y + 0.3 * e_y_dot + 1.0 * e_psi + 0.1 * e_psi_dot > 0))
        state = ts.observation["state"]
        if ts.last():
            state = env.reset().observation["state"]
    return time.process_time() - start


def kinematic_seconds(batch, horizon):
    rng = np.random.default_rng(0)
    start_states = np.c_[np.zeros((batch, 3)), rng.uniform(0, 5, batch)]
    a, phi = rng.uniform(-3, 3, (horizon, batch)), rng.uniform(-0.4, 0.4, (horizon, batch))
    start = time.perf_counter()
    bicycle.simulate_kinematic(start_states, a, phi, 0.01)
    return time.perf_counter() - start


def single_track_seconds(batch, horizon):
    rng = np.random.default_rng(0)
    start_states = bicycle.single_track_from_rear_axle(np.c_[np.zeros((batch, 3)), rng.uniform(1, 5, batch)])
    a, phi = rng.uniform(-3, 3, (horizon, batch)), rng.uniform(-0.4, 0.4, (horizon, batch))
    start = time.perf_counter()
    bicycle.simulate_single_track(start_states, a, phi, 0.01)
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--horizon", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    actions = np.c_[rng.uniform(-9.51, 9.51, 200), rng.uniform(-0.4189, 0.4189, 200)]
    fresh = np.c_[rng.uniform(-9.51, 9.51, args.steps), rng.uniform(-0.4189, 0.4189, args.steps)]

    raw = args.steps / best_of(args.repeats, lambda: raw_seconds(args.steps, actions))
    drive = args.steps / best_of(args.repeats, lambda: drive_seconds(args.steps, actions))
    jitter = args.steps / best_of(args.repeats, lambda: drive_seconds(args.steps, fresh, hold=1))
    lane_steps = args.steps // 2
    lane = lane_steps / best_of(args.repeats, lambda: lane_seconds("lane", lane_steps))
    lane_rigid = lane_steps / best_of(args.repeats, lambda: lane_seconds("lane", lane_steps, "rigid"))
    lane_c = lane_steps / best_of(args.repeats, lambda: lane_seconds("lane_continuous", lane_steps))
    before_after = {"before": lane_on(BEFORE_LIMIT.read_text()), "racing": lane_on(BEFORE_RACING.read_text()),
                    "after": lane_on(model_path(vehicle.model_filename("slip")).read_text())}
    best = {key: float("inf") for key in before_after}
    for _ in range(args.repeats):  # interleaved, so both see the same load
        for key, env in before_after.items():
            best[key] = min(best[key], lane_cpu_seconds(env, lane_steps))
    lane_rate = {key: lane_steps / t for key, t in best.items()}
    states = args.batch * args.horizon
    kin = states / best_of(args.repeats, lambda: kinematic_seconds(args.batch, args.horizon))
    st = states / best_of(args.repeats, lambda: single_track_seconds(args.batch, args.horizon))

    lane_dt = f1tenth.LANE_CONTROL_TIMESTEP
    rows = [
        (f"raw mj_step x{round(DRIVE_DT / vehicle.F1TENTH.timestep)} on f1tenth_slip.xml (physics only)", f"{raw:,.0f} steps/s", f"{raw * DRIVE_DT:.1f}x real time",
         "reference"),
        ("f1tenth/drive, 100 Hz, slip tyre", f"{drive:,.0f} steps/s", f"{drive * DRIVE_DT:.1f}x real time",
         f"{drive * DRIVE_DT / 30:.2f} of goal 30x; {drive / raw:.2f} of raw"),
        ("f1tenth/drive, 100 Hz, a new random action every step", f"{jitter:,.0f} steps/s",
         f"{jitter * DRIVE_DT:.1f}x real time", f"{jitter * DRIVE_DT / 30:.2f} of goal 30x"),
        ("f1tenth/lane, 50 Hz, slip tyre", f"{lane:,.0f} steps/s", f"{lane * lane_dt:.1f}x real time",
         f"{lane * lane_dt / 30:.2f} of 30x; {lane / lane_rigid:.2f} of rigid (goal >= 0.8)"),
        ("f1tenth/lane, 50 Hz, rigid tyre", f"{lane_rigid:,.0f} steps/s", f"{lane_rigid * lane_dt:.1f}x real time",
         "reference for the slip tyre"),
        ("f1tenth/lane_continuous, 50 Hz, slip tyre", f"{lane_c:,.0f} steps/s", f"{lane_c * lane_dt:.1f}x real time",
         f"{lane_c * lane_dt / 30:.2f} of 30x"),
        ("f1tenth/lane public step, before issue 21 (CPU time)", f"{lane_rate['before']:,.0f} steps/s",
         f"{lane_rate['before'] * lane_dt:.1f}x real time", "reference"),
        ("f1tenth/lane public step, before issue 29 (a0e12d3's model, CPU time)", f"{lane_rate['racing']:,.0f} steps/s",
         f"{lane_rate['racing'] * lane_dt:.1f}x real time", "reference"),
        ("f1tenth/lane public step, today's model (CPU time)", f"{lane_rate['after']:,.0f} steps/s",
         f"{lane_rate['after'] * lane_dt:.1f}x real time",
         f"{lane_rate['after'] / lane_rate['before']:.3f} of before issue 21 (goal >= 1.0); "
         f"{lane_rate['after'] / lane_rate['racing']:.3f} of before issue 29"),
        (f"kinematic bicycle, batch {args.batch}, RK4", f"{kin:,.0f} state-steps/s", "",
         f"{kin / 1e6:.2f} of goal 1e6"),
        (f"single-track model, batch {args.batch}, RK4", f"{st:,.0f} state-steps/s", "",
         f"{st / kin:.2f} of kinematic"),
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    header = ("benchmark", "rate", "real time", "ratio")
    widths = [max(w, len(h)) for w, h in zip(widths, header)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print("| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |")


if __name__ == "__main__":
    main()
