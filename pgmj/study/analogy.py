"""The paper's analogy, measured: the pole's angle θ against the car's heading error e_ψ.

Both MJCF models are linearised through MuJoCo (`mujoco.mjd_transitionFD`,
centred differences) and set beside the analytic linearisations they replace:

| system   | MuJoCo linearisation about                     | analytic reference                              |
|----------|------------------------------------------------|-------------------------------------------------|
| pole     | upright at rest, no force                       | Gym's equations about θ = 0 (docs/REFERENCE.md)       |
| car      | straight driving at the lane speed, φ = 0      | kinematic bicycle in path coordinates:           |
|          |                                                | ė_y = v·sin e_ψ ≈ v·e_ψ, ė_ψ = v·tan φ / L ≈ (v/L)·φ |

Discrete maps are per control step (0.02 s for both tasks). Continuous
eigenvalues are log(λ_d)/τ. The car's full MuJoCo state (free chassis, four
spinning wheels, two steering hinges) is reduced to lane coordinates by
consistent perturbations: an e_ψ perturbation turns the chassis and its
velocity together (no sideslip), so each column of the reduced matrix is
the full map applied to a physically meaningful state. An ė_y perturbation at a
fixed heading is a sideslip (rear-axle lateral velocity v_y = ė_y − v·e_ψ), and ė_ψ
is the yaw rate r: on the slip car (the default tyre) these two states have
dynamics of their own, which `slip_modes` sets beside the linear single-track
model (`pgmj.reference.bicycle.linear_single_track`) and the kinematic bicycle (where both
are algebraic: v_y = 0, r = v·φ/L). `heading_course` measures the difference
between heading and course (the rear sideslip β_r) at the lane task's
curvatures.
"""

import dataclasses
import math

import mujoco
import numpy as np

from pgmj.reference import bicycle
from pgmj.tasks import cartpole, f1tenth
from pgmj.reference.gym_cartpole import gym_linearisation, zero_order_hold
from pgmj.training.files import atomic_save_figure

GYM = cartpole.GYM
CAR = f1tenth.CAR
MARGINAL = 0.05  # 1/s: an eigenvalue whose real part is this close to 0 counts as marginal
TAU = cartpole.CONTROL_TIMESTEP  # both tasks act at 50 Hz
GYM_ORDER = [0, 2, 1, 3]  # MuJoCo's (x, θ, ẋ, θ̇) -> Gym's (x, ẋ, θ, θ̇)


def continuous_eigenvalues(a_discrete, tau=TAU):
    return np.log(np.linalg.eigvals(a_discrete).astype(complex)) / tau


def _per_control_step(a, b, substeps):
    """The map over `substeps` physics steps with the control held: A^n and Σ A^k B."""
    a_n, b_n = np.eye(len(a)), np.zeros_like(b)
    for _ in range(substeps):
        a_n, b_n = a @ a_n, a @ b_n + b
    return a_n, b_n


def _transition_fd(physics):
    model, data = physics.model.ptr, physics.data.ptr
    n = 2 * model.nv + model.na
    a, b = np.zeros((n, n)), np.zeros((n, model.nu))
    mujoco.mjd_transitionFD(model, data, 1e-6, True, a, b, None, None)
    return a, b


# --- the pole ---------------------------------------------------------------

FD_TIMESTEP = 1e-4  # s: mjd_transitionFD does not support RK4, so it differentiates fine Euler steps


def mujoco_cartpole_linearisation():
    """Discrete A, B per control step of the MJCF cart-pole about upright, Gym's state order.

    The model's RK4 is not supported by `mjd_transitionFD`, so a copy of the model is
    differentiated with semi-implicit Euler at 1e-4 s and the map composed over 0.02 s.
    """
    env = cartpole.balance_continuous()
    physics = env.physics
    physics.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    physics.model.opt.timestep = FD_TIMESTEP
    with physics.reset_context():
        physics.set_gym_state(np.zeros(4))
    a, b = _transition_fd(physics)
    a, b = _per_control_step(a, b, round(TAU / FD_TIMESTEP))
    return a[np.ix_(GYM_ORDER, GYM_ORDER)], b[GYM_ORDER]


# --- the car ----------------------------------------------------------------

def bicycle_lane_linearisation(speed, wheelbase=CAR.wheelbase):
    """Continuous A, B of the kinematic bicycle in path coordinates, state (e_y, e_ψ), input φ."""
    a = np.array([[0.0, speed], [0.0, 0.0]])
    b = np.array([[0.0], [speed / wheelbase]])
    return a, b


def _settled_straight_car(speed, tyre=f1tenth.DEFAULT_TYRE):
    """The drive task's car rolling straight along +x at `speed`, settled for 0.5 s."""
    env = f1tenth.drive(initial_speed=speed, tyre=tyre)
    env.reset()
    for _ in range(int(0.5 / env.control_timestep())):
        env.step(np.zeros(2))
    return env


def mujoco_lane_linearisation(speed=2.0, tyre=f1tenth.DEFAULT_TYRE):
    """Discrete maps per control step of the MJCF car about straight driving, in lane coordinates.

    Returns (a4, b4, a2, b2, full_eigenvalues): the 4-state map on (e_y, ė_y, e_ψ, ė_ψ), the
    2-state map on (e_y, e_ψ), both with input φ, and the continuous eigenvalues of the full state.
    """
    env = _settled_straight_car(speed, tyre)
    physics = env.physics
    nv = physics.model.nv
    theta = physics.heading()
    a, b = _transition_fd(physics)
    steer = [physics.model.name2id(name, "actuator") for name in ("steer_left", "steer_right")]
    b_phi = b[:, steer].sum(axis=1, keepdims=True)  # both Ackermann angles move 1:1 with φ at φ = 0
    a_n, b_n = _per_control_step(a, b_phi, round(TAU / physics.timestep()))
    full_eigenvalues = continuous_eigenvalues(a_n)

    # Lane coordinates of a full tangent-space state (dq: 0..nv-1, dv: nv..2nv-1), at heading θ.
    normal = np.array((-math.sin(theta), math.cos(theta)))
    v = physics.speed()
    c = np.zeros((4, 2 * nv))
    c[0, 0:2] = normal                 # e_y
    c[1, nv:nv + 2] = normal           # ė_y (world-frame linear velocity of the free joint)
    c[2, 5] = 1.0                      # e_ψ (rotation about the body z, vertical here)
    c[3, nv + 5] = 1.0                 # ė_ψ (body-frame angular velocity about z)
    r = np.zeros((2 * nv, 4))          # consistent perturbations, one column per lane coordinate
    r[0:2, 0] = normal
    r[nv:nv + 2, 1] = normal
    r[5, 2] = 1.0
    r[nv:nv + 2, 2] = v * normal       # the velocity turns with the chassis
    r[nv + 5, 3] = 1.0
    keep = [0, 2]
    a2, b2 = (c @ a_n @ r)[np.ix_(keep, keep)], (c @ b_n)[keep]
    # the 4-state map needs c·r = 1: an e_ψ perturbation at a fixed ė_y turns the chassis alone (a sideslip)
    r[nv:nv + 2, 2] = 0.0
    a4, b4 = c @ a_n @ r, c @ b_n
    return a4, b4, a2, b2, full_eigenvalues


def lane_from_slip_coordinates(speed):
    """T with (e_y, ė_y, e_ψ, ė_ψ) = T·(e_y, e_ψ, v_y, r): ė_y = v·e_ψ + v_y, ė_ψ = r (a straight lane)."""
    return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, speed, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


@dataclasses.dataclass
class SlipModes:
    """The car's lane dynamics with yaw rate and sideslip, per model, in (e_y, ė_y, e_ψ, ė_ψ)."""
    speed: float
    eig_mujoco_slip: np.ndarray      # continuous, of the discrete 4-state map (1/s)
    eig_mujoco_rigid: np.ndarray
    eig_single_track: np.ndarray     # continuous, of `bicycle.linear_single_track`
    modes_single_track: np.ndarray   # eigenvectors (columns) in (e_y, e_ψ, v_y, r), unit length
    a4_single_track: np.ndarray      # discrete per control step, lane coordinates
    b4_single_track: np.ndarray


def slip_modes(speed=2.0) -> SlipModes:
    a_st, b_st = bicycle.linear_single_track(speed, CAR)
    t = lane_from_slip_coordinates(speed)
    a_lane, b_lane = t @ a_st @ np.linalg.inv(t), t @ b_st
    a4, b4 = zero_order_hold(a_lane, b_lane, TAU)
    values, vectors = np.linalg.eig(a_st)
    order = np.argsort(-values.real)
    eig = {tyre: continuous_eigenvalues(mujoco_lane_linearisation(speed, tyre)[0]) for tyre in ("slip", "rigid")}
    return SlipModes(speed, eig["slip"], eig["rigid"], values[order], vectors[:, order], a4, b4)


@dataclasses.dataclass
class HeadingCourse:
    """Heading minus course (the rear axle's sideslip β_r) on a steady circle of the lane's curvature."""
    radius: float
    lateral_accel: float       # v²/ρ of the lane
    beta_mujoco_slip: float    # rad, measured on the slip car
    beta_mujoco_rigid: float
    beta_single_track: float   # −(a_y/g)/(μ C_Sr), the ST steady state (KS: 0 by construction)


def heading_course(speed=2.0, track=None):
    """β_r at the lane's typical (median |κ|) and tightest curvature, at the lane speed."""
    from pgmj.checks.car_measure import steady_circle
    track = f1tenth.Lane(random=0).track if track is None else track
    out = []
    for kappa in (float(np.median(np.abs(track.curvature))), float(np.abs(track.curvature).max())):
        steer = math.atan(CAR.wheelbase * kappa)
        circles = {tyre: steady_circle(speed, steer, tyre=tyre) for tyre in ("slip", "rigid")}
        a_y = speed ** 2 * kappa
        out.append(HeadingCourse(1 / kappa, a_y, circles["slip"].rear_sideslip, circles["rigid"].rear_sideslip,
                                 -float(bicycle.steady_state_rear_sideslip(a_y, CAR))))
    return out


# --- impulses -----------------------------------------------------------------

def impulse_responses(duration=2.0, speed=2.0):
    """θ(t) after one control step of +10 N from upright rest, and e_ψ(t) after one control step
    of full right steer (the mirrored action, `LANE_STEER_BY_ACTION[1]`) from straight driving."""
    steps = round(duration / TAU)
    env = cartpole.balance_continuous()
    physics = env.physics
    with physics.reset_context():
        physics.set_gym_state(np.zeros(4))
    theta = [0.0]
    for k in range(steps):
        physics.push(GYM.force_mag if k == 0 else 0.0)
        physics.step(env.n_sub_steps)
        theta.append(physics.pole_angle())

    car = _settled_straight_car(speed)
    p = car.physics
    x0, y0, psi0 = p.rear_axle_pose()
    per_step = round(TAU / car.control_timestep())
    psi, e_y = [0.0], [0.0]
    for k in range(steps):
        steer = f1tenth.LANE_STEER_BY_ACTION[1] if k == 0 else 0.0
        for _ in range(per_step):
            car.step(np.array((0.0, steer)))
        x, y, heading = p.rear_axle_pose()
        psi.append(math.remainder(heading - psi0, 2 * math.pi))
        e_y.append(-(x - x0) * math.sin(psi0) + (y - y0) * math.cos(psi0))
    t = np.arange(steps + 1) * TAU
    return t, np.array(theta), np.array(psi), np.array(e_y)


@dataclasses.dataclass
class Analogy:
    speed: float
    pole_a_mujoco: np.ndarray
    pole_b_mujoco: np.ndarray
    pole_a_gym: np.ndarray
    pole_b_gym: np.ndarray
    pole_eig_mujoco: np.ndarray  # continuous, rad/s
    pole_eig_gym: np.ndarray
    car_a4: np.ndarray
    car_b4: np.ndarray
    car_a2_mujoco: np.ndarray
    car_b2_mujoco: np.ndarray
    car_a2_bicycle: np.ndarray
    car_b2_bicycle: np.ndarray
    car_eig_lane_mujoco: np.ndarray
    car_eig_full_mujoco: np.ndarray
    impulse: tuple
    slip: SlipModes = None
    heading_course: list = None


def measure(speed=2.0) -> Analogy:
    pole_a, pole_b = mujoco_cartpole_linearisation()
    gym_a_c, gym_b_c = gym_linearisation()
    gym_a, gym_b = zero_order_hold(gym_a_c, gym_b_c, TAU)
    a4, b4, a2, b2, full = mujoco_lane_linearisation(speed)
    bic_a, bic_b = zero_order_hold(*bicycle_lane_linearisation(speed), TAU)
    return Analogy(speed, pole_a, pole_b, gym_a, gym_b, continuous_eigenvalues(pole_a),
                   np.linalg.eigvals(gym_a_c).astype(complex), a4, b4, a2, b2, bic_a, bic_b,
                   continuous_eigenvalues(a2), full, impulse_responses(speed=speed), slip_modes(speed),
                   heading_course(speed))


def _matrix(m, digits=4):
    return "<br>".join("[" + ", ".join(f"{v: .{digits}f}" for v in row) + "]" for row in np.atleast_2d(m))


def format_eigenvalues(values) -> str:
    """Eigenvalues, largest real part first, as "+a.aaa, -b.bbb+c.cccj"."""
    def signed(x):  # to the printed digits first, so that −0.0004 reads +0.000, never a signed zero
        return f"{round(float(x), 3) + 0.0:+.3f}"

    values = sorted(values, key=lambda z: -z.real)
    return ", ".join(signed(z.real) + (signed(z.imag) + "j" if round(float(z.imag), 3) != 0 else "") for z in values)


def _first_crossing(t, values, limit):
    above = np.nonzero(values > limit)[0]
    return f"{t[above[0]]:.2f} s" if len(above) else f"more than {t[-1]:.0f} s"


def format_analogy(an: Analogy) -> str:
    t, theta, psi, e_y = an.impulse
    unstable = max(z.real for z in an.pole_eig_mujoco)
    doubling = math.log(2) / unstable
    full = an.car_eig_full_mujoco
    marginal = sum(abs(z.real) < MARGINAL for z in full)
    i1 = int(round(1.0 / TAU))
    lines = [
        f"Linearisations per control step (τ = {TAU} s); the car at {an.speed} m/s.",
        "",
        "| system | model | A (discrete) | B | continuous eigenvalues (1/s) |",
        "|---|---|---|---|---|",
        f"| pole (x, ẋ, θ, θ̇), F [N] | MuJoCo | {_matrix(an.pole_a_mujoco)} | {_matrix(an.pole_b_mujoco.T)} |"
        f" {format_eigenvalues(an.pole_eig_mujoco)} |",
        f"| | Gym's equations | {_matrix(an.pole_a_gym)} | {_matrix(an.pole_b_gym.T)} | {format_eigenvalues(an.pole_eig_gym)} |",
        f"| car (e_y, e_ψ), φ [rad] | MuJoCo | {_matrix(an.car_a2_mujoco)} | {_matrix(an.car_b2_mujoco.T)} |"
        f" {format_eigenvalues(an.car_eig_lane_mujoco)} |",
        f"| | kinematic bicycle | {_matrix(an.car_a2_bicycle)} | {_matrix(an.car_b2_bicycle.T)} | +0.000, +0.000 |",
        f"| car (e_y, ė_y, e_ψ, ė_ψ), φ | MuJoCo | {_matrix(an.car_a4)} | {_matrix(an.car_b4.T)} |"
        f" {format_eigenvalues(continuous_eigenvalues(an.car_a4))} |",
        "",
        f"The car's full MuJoCo state has {len(full)} linear modes: largest real part {max(z.real for z in full):+.3f}"
        f" 1/s, {marginal} within ±{MARGINAL} 1/s of marginal, the slowest decaying of the rest at"
        f" {sorted(z.real for z in full if abs(z.real) >= MARGINAL)[-1] if len(full) > marginal else float('nan'):+.2f} 1/s.",
        "",
        "What is similar and what is not:",
        f"- The pole is unstable: an eigenvalue of {unstable:+.3f} 1/s (Gym: {max(an.pole_eig_gym.real):+.3f}),"
        f" so a tilt doubles every {doubling * 1000:.0f} ms. The car's lane dynamics are marginal: both"
        f" (e_y, e_ψ) eigenvalues are {format_eigenvalues(an.car_eig_lane_mujoco)} 1/s, a double integrator from φ to e_y.",
        f"- After the same one-step impulse (0.02 s of full action), the pole passed the 12° limit after"
        f" {_first_crossing(t, np.abs(theta), GYM.theta_threshold)} and kept falling;"
        f" the car's heading error settled at {abs(psi[i1]):.4f} rad and was {abs(psi[-1]):.4f} rad"
        f" after {t[-1]:.0f} s, while its offset e_y drifted linearly to {abs(e_y[-1]):.3f} m.",
        f"- Sign: the cart-pole action that raises θ (push −x) mirrors the steer that raises e_ψ (full left)."
        f" Per control step a −1 N push adds {-an.pole_b_mujoco[3, 0]:.4f} rad/s to θ̇; +1 rad of φ adds"
        f" {an.car_b2_mujoco[1, 0]:.4f} rad to e_ψ in MuJoCo against {an.car_b2_bicycle[1, 0]:.4f} in the"
        " kinematic bicycle, which has no steering servo: the MJCF wheels reach the commanded angle only"
        " during the step.",
        "- So the analogy holds for the sign structure and the observation layout, not for the dynamics:"
        " the pole must be caught before it falls; the car's heading stays wherever it is put, and only the"
        " offset integrates it.",
    ]
    if an.slip is not None:
        lines += ["", *_format_slip(an.slip, an.heading_course)]
    return "\n".join(lines)


def _format_slip(sm: SlipModes, hc) -> list:
    names = ("e_y", "e_ψ", "v_y", "r")
    modes = []
    for k, value in enumerate(sm.eig_single_track):
        vector = sm.modes_single_track[:, k].real
        vector = vector / vector[np.argmax(np.abs(vector))]
        modes.append(f"| {value.real:+.2f} | " + " | ".join(f"{x:+.3f}" for x in vector) + " |")
    lines = [
        f"With yaw rate and sideslip (the car at {sm.speed} m/s, state (e_y, ė_y, e_ψ, ė_ψ); ė_y at a fixed"
        " heading is the rear axle's sideslip velocity v_y, ė_ψ the yaw rate r):",
        "",
        "| model | continuous eigenvalues of the lane map (1/s) |",
        "|---|---|",
        f"| MuJoCo, slip tyre | {format_eigenvalues(sm.eig_mujoco_slip)} |",
        f"| single-track model (ST), linear | {format_eigenvalues(sm.eig_single_track)} |",
        f"| MuJoCo, rigid tyre | {format_eigenvalues(sm.eig_mujoco_rigid)} |",
        "| kinematic bicycle (KS) | +0.000, +0.000 (v_y ≡ 0 and r = v·φ/L: no yaw or sideslip dynamics) |",
        "",
        "The ST model's modes (eigenvectors over (e_y, e_ψ, v_y, r), largest entry 1):",
        "",
        "| eigenvalue (1/s) | " + " | ".join(names) + " |",
        "|---|---|---|---|---|",
        *modes,
        "",
        "Two modes are the lane's double integrator (marginal, as in the kinematic bicycle); the two yaw–sideslip"
        " modes are fast and stable, so after a steering step the car's yaw rate settles within"
        f" ~{3 / abs(sm.eig_single_track[2].real) * 1000:.0f} ms: on the lane's time scale the slip car is"
        " still the kinematic car, with a heading that differs from its course by the sideslip β_r:",
        "",
        "| lane curvature | radius m | a_y m/s² | β_r slip car ° | β_r ST ° | β_r rigid car ° | β_r KS ° |",
        "|---|---|---|---|---|---|---|",
        *(f"| {name} | {h.radius:.2f} | {h.lateral_accel:.2f} | {math.degrees(h.beta_mujoco_slip):+.3f} | "
          f"{math.degrees(h.beta_single_track):+.3f} | {math.degrees(h.beta_mujoco_rigid):+.3f} | 0 |"
          for name, h in zip(("typical (median)", "tightest"), hc or ())),
    ]
    return lines


def plot_impulse(an: Analogy, path):
    from pgmj.rendering.figures import subplots

    t, theta, psi, e_y = an.impulse
    fig, ax = subplots(figsize=(7, 4))
    ax.plot(t, theta / GYM.theta_threshold, label="pole θ / 12° (cart-pole, +10 N for 0.02 s)")
    ax.plot(t, -psi / 0.5, label="car −e_ψ / 0.5 rad (full right steer for 0.02 s)")
    ax.plot(t, -e_y / 0.4, "--", label="car −e_y / 0.4 m")
    ax.axhline(-1, color="grey", lw=0.5)
    ax.axhline(1, color="grey", lw=0.5)
    ax.set_ylim(-3, 3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("response / termination limit")
    ax.set_title("The same impulse: the pole falls, the car's heading holds")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=110)
