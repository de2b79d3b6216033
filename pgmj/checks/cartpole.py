"""The MJCF cart-pole against Gym's CartPole equations (docs/REFERENCE.md).

The reference is the analytic system integrated finely (our own RK4 at 1e-4 s,
zero-order hold on the force over each 0.02 s control period), not Gym's own
0.02 s explicit Euler, which is itself inexact; `gym_euler_rollout` gives that
one so its error can be measured too.

    pgmj validate cartpole [--starts 200] [--steps 50] [--episodes 500] [--seed 0] [--model FILE]

It prints the comparison and then `GOALS`, each beside its measured figure with
PASS or FAIL, and exits 1 if any goal fails. ``--model`` checks another MJCF
file (e.g. a deliberately broken copy) in place of ``models/cartpole.xml``.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np

from pgmj.checks.goals import Goal, exit_status, format_verdicts, judge
from pgmj.reference.gym_cartpole import (GYM, gym_euler_rollout, gym_linearisation,  # noqa: F401  (the reference)
                                         gym_state_derivative, zero_order_hold)
from pgmj.reference.rk4 import rk4_step
from pgmj.tasks import cartpole
from pgmj.tasks.models import model_path
FINE_DT = 1e-4  # s, the reference's RK4 step
EPISODE_STEPS = 200  # random pushes topple the pole in ~10-60 steps

# The pass criteria, keyed by `CartPoleReport`'s fields. Measured with the defaults (200 starts x 50 steps,
# 500 episodes, seed 0): 2.4e-8 m, 3.0e-7 rad, 100%. Gym's own Euler misses these by 3-4 orders of magnitude.
GOALS = (
    Goal("max_abs_dx_mujoco", f"MuJoCo vs RK4 at {FINE_DT:g} s: max abs(Δx) over the trajectories", "<=", 1e-6, "m"),
    Goal("max_abs_dtheta_mujoco", f"MuJoCo vs RK4 at {FINE_DT:g} s: max abs(Δθ) over the trajectories", "<=", 1e-6,
         "rad"),
    Goal("termination_agreement_mujoco", "random-policy episodes ending on the same step as RK4 (fraction)", ">=",
         0.99),
)


def rk4_rollout(start, forces, dt=FINE_DT, tau=GYM.tau):
    """States at each control instant: (batch, steps + 1, 4), forces (batch, steps) held over tau."""
    substeps = round(tau / dt)
    if not math.isclose(substeps * dt, tau, rel_tol=1e-9):
        raise ValueError(f"the fine step {dt} must divide the control period {tau}")
    state = np.array(start, dtype=np.float64)
    forces = np.asarray(forces, dtype=np.float64)
    states = [state]
    for k in range(forces.shape[-1]):
        force = forces[..., k]
        for _ in range(substeps):
            state = rk4_step(gym_state_derivative, state, dt, force)
        states.append(state)
    return np.stack(states, axis=-2)


def mujoco_rollout(start, forces, model_file=None):
    """The MJCF model (``models/cartpole.xml`` or `model_file`) driven by the same forces:
    (batch, steps + 1, 4) in Gym's order."""
    physics = cartpole.Physics.from_xml_path(str(model_file or model_path("cartpole.xml")))
    substeps = round(cartpole.CONTROL_TIMESTEP / physics.timestep())
    if not math.isclose(substeps * physics.timestep(), cartpole.CONTROL_TIMESTEP, rel_tol=1e-9):
        raise ValueError(f"the model's timestep {physics.timestep()} s must divide the control period"
                         f" {cartpole.CONTROL_TIMESTEP} s")
    start, forces = np.atleast_2d(start), np.atleast_2d(forces)
    out = np.empty((len(start), forces.shape[1] + 1, 4))
    for i, (state, row) in enumerate(zip(start, forces)):
        with physics.reset_context():
            physics.set_gym_state(state)
        out[i, 0] = physics.gym_state()
        for k, force in enumerate(row):
            physics.push(force)
            physics.step(substeps)
            out[i, k + 1] = physics.gym_state()
    return out


def _random_problem(starts, steps, seed):
    rng = np.random.default_rng(seed)
    start = rng.uniform(-GYM.start_range, GYM.start_range, size=(starts, 4))
    forces = GYM.force_mag * np.where(rng.random((starts, steps)) < 0.5, -1.0, 1.0)
    return start, forces


def _terminated(states, c=GYM):
    return (np.abs(states[..., 2]) > c.theta_threshold) | (np.abs(states[..., 0]) > c.x_threshold)


def _termination_steps(states):
    """Index of the first control step (1-based) at which the episode ends; 0 if it never does."""
    done = _terminated(states[:, 1:])
    return np.where(done.any(axis=1), done.argmax(axis=1) + 1, 0)


@dataclasses.dataclass
class CartPoleReport:
    starts: int
    steps: int
    max_abs_dx_mujoco: float  # m
    max_abs_dtheta_mujoco: float  # rad
    max_abs_dx_gym_euler: float
    max_abs_dtheta_gym_euler: float
    max_abs_dtheta_gym_euler_upright: float  # while the reference pole is within the 12° threshold
    episodes: int
    termination_agreement_mujoco: float  # fraction of episodes ending on the same step
    termination_agreement_gym_euler: float
    mean_abs_termination_shift_gym_euler: float  # steps


def validate(starts=200, steps=50, episodes=500, seed=0, model_file=None) -> CartPoleReport:
    """Trajectory errors over `steps` from random starts/pushes, and termination agreement."""
    start, forces = _random_problem(starts, steps, seed)
    reference = rk4_rollout(start, forces)
    mj = mujoco_rollout(start, forces, model_file)
    euler = gym_euler_rollout(start, forces)

    # Random-policy episodes, long enough for (nearly) every one to end.
    ep_start, ep_forces = _random_problem(episodes, EPISODE_STEPS, seed + 1)
    ref_end = _termination_steps(rk4_rollout(ep_start, ep_forces))
    mj_end = _termination_steps(mujoco_rollout(ep_start, ep_forces, model_file))
    euler_end = _termination_steps(gym_euler_rollout(ep_start, ep_forces))
    return CartPoleReport(
        starts=starts, steps=steps,
        max_abs_dx_mujoco=float(np.abs(mj[..., 0] - reference[..., 0]).max()),
        max_abs_dtheta_mujoco=float(np.abs(mj[..., 2] - reference[..., 2]).max()),
        max_abs_dx_gym_euler=float(np.abs(euler[..., 0] - reference[..., 0]).max()),
        max_abs_dtheta_gym_euler=float(np.abs(euler[..., 2] - reference[..., 2]).max()),
        max_abs_dtheta_gym_euler_upright=float(np.abs(euler[..., 2] - reference[..., 2])[
            np.cumsum(_terminated(reference), axis=1) == 0].max()),
        episodes=episodes,
        termination_agreement_mujoco=float(np.mean(mj_end == ref_end)),
        termination_agreement_gym_euler=float(np.mean(euler_end == ref_end)),
        mean_abs_termination_shift_gym_euler=float(np.mean(np.abs(euler_end - ref_end))),
    )


def format_report(report: CartPoleReport) -> str:
    r = report
    return "\n".join([
        f"Cart-pole vs Gym's equations (RK4 at {FINE_DT:g} s), {r.starts} random starts x {r.steps} steps,"
        f" {r.episodes} random-policy episodes",
        "",
        "| integrator                 | max abs dx (m) | max abs dtheta (rad) | same termination step |",
        "|----------------------------|----------------|----------------------|-----------------------|",
        f"| MuJoCo (the MJCF model)    | {r.max_abs_dx_mujoco:14.3e} | {r.max_abs_dtheta_mujoco:20.3e} |"
        f" {100 * r.termination_agreement_mujoco:20.1f}% |",
        f"| Gym's Euler at 0.02 s      | {r.max_abs_dx_gym_euler:14.3e} | {r.max_abs_dtheta_gym_euler:20.3e} |"
        f" {100 * r.termination_agreement_gym_euler:20.1f}% |",
        "",
        f"While the pole is still up (abs(theta) <= 12°), Gym's Euler is off by up to"
        f" {r.max_abs_dtheta_gym_euler_upright:.3e} rad.",
        f"Gym's Euler ends an episode {r.mean_abs_termination_shift_gym_euler:.2f} steps away from the fine"
        " solution on average.",
    ])


def add_arguments(parser):
    parser.add_argument("--starts", type=int, default=200, help="random starts for the trajectory errors")
    parser.add_argument("--steps", type=int, default=50, help="control steps per trajectory")
    parser.add_argument("--episodes", type=int, default=500, help="random-policy episodes for termination")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", default=None, metavar="FILE",
                        help="an MJCF cart-pole to check instead of models/cartpole.xml (e.g. a modified copy)")


def verdicts(report: CartPoleReport):
    return judge(GOALS, dataclasses.asdict(report))


def run(args):
    for name in ("starts", "steps", "episodes"):
        if getattr(args, name) <= 0:
            raise ValueError(f"--{name} must be a positive integer, got {getattr(args, name)}")
    if args.model is not None and not Path(args.model).is_file():
        raise FileNotFoundError(f"--model {args.model!r} is not a file")
    report = validate(args.starts, args.steps, args.episodes, args.seed, args.model)
    results = verdicts(report)
    print(format_report(report))
    print()
    print(format_verdicts(results, "Goals (`pgmj.checks.cartpole.GOALS`)"))
    return exit_status(results)
