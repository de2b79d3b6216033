"""The car's lane dynamics linearised with the action as the lane tasks give it: through the steering servo.

`pgmj.study.analogy` linearises the car from the servo's reference φ. The tasks do not act on φ:

| task                     | action                          | what reaches the wheels each control step of τ = 0.02 s         |
|--------------------------|---------------------------------|------------------------------------------------------------------|
| ``f1tenth/lane``         | 0 or 1 (`LANE_STEER_BY_ACTION`)  | φ_ref moves toward ±steer_max by at most steer_rate_max·τ (`bicycle.steer_rate_step`): a steering-rate command u = φ̇ = ±3.2 rad/s, until φ_ref reaches the lock |
| ``f1tenth/lane_continuous`` | the target φ (rad)           | φ_ref moves to the target when it is within steer_rate_max·τ = 0.064 rad, else by that much toward it |

In both, the new φ_ref is set before the step's physics runs and held through it; the front wheels'
position servos (kp 80 N·m/rad on a ~0.5 g·m² hinge: settling in a few ms) follow it within the step.
So per control step, with φ_ref the angle held during the last step:

    rate (lane):             φ_ref(k+1) = φ_ref(k) + τ·u(k),   the plant sees φ = φ_ref(k+1) over step k
    target (lane_continuous): φ_ref(k+1) = φ_target(k)          (the small-signal map: no rate limit below 0.064 rad)

The state gains φ_ref: the discrete lane task's action is one integrator more than the φ the analogy
linearises from, and the continuous one is φ itself one step later (the rate limit is a saturation, not a
small-signal dynamic). The plants, continuous in time with input φ held over the step (zero-order hold),
output the lane observation (e_y, ė_y, e_ψ, ė_ψ):

| plant          | state                    | output = C·x + D·φ                                      | source |
|----------------|--------------------------|---------------------------------------------------------|--------|
| ``single-track`` | (e_y, ė_y, e_ψ, ė_ψ)   | the state (C = I, D = 0)                                 | `bicycle.linear_single_track` in lane coordinates: the slip car (the tasks' default tyre) |
| ``kinematic``  | (e_y, e_ψ)               | (e_y, v·e_ψ, e_ψ, (v/L)·φ)                               | the kinematic bicycle (KS), linear about straight driving: the rigid car |

`mujoco_step_jacobian` differentiates the car task's own control step (`f1tenth.drive` at the lane's 50 Hz,
centred differences, from straight driving) so that tests check these maps against the simulator.
"""

import math

import numpy as np

from pgmj.reference import bicycle
from pgmj.reference.vehicle import ackermann_angles
from pgmj.reference.gym_cartpole import zero_order_hold
from pgmj.study.analogy import bicycle_lane_linearisation, lane_from_slip_coordinates
from pgmj.tasks import f1tenth

CAR = f1tenth.CAR
TAU = f1tenth.LANE_CONTROL_TIMESTEP
PLANTS = ("single-track", "kinematic")
ACTIONS = {"rate": "f1tenth/lane", "target": "f1tenth/lane_continuous"}  # the input as each task gives it
OBSERVATION = ("e_y", "ė_y", "e_ψ", "ė_ψ")


def rate_of_action(action: int) -> float:
    """φ̇ (rad/s) that the lane's discrete `action` commands from φ_ref = 0: the steering-rate rule over one step."""
    target = f1tenth.LANE_STEER_BY_ACTION[action]
    return bicycle.steer_rate_step(0.0, float(target), TAU, CAR) / TAU


def linear_range() -> float:
    """The largest φ_ref change a step makes (rad): the continuous task's map is linear below it."""
    return CAR.steer_rate_max * TAU


def lane_plant(speed: float, plant: str = "single-track"):
    """Continuous (A, B, C, D) about straight driving at `speed`: state as the module doc's table, input φ,
    output (e_y, ė_y, e_ψ, ė_ψ)."""
    if plant == "single-track":
        a_st, b_st = bicycle.linear_single_track(speed, CAR)
        t = lane_from_slip_coordinates(speed)
        return t @ a_st @ np.linalg.inv(t), t @ b_st, np.eye(4), np.zeros((4, 1))
    if plant == "kinematic":
        a, b = bicycle_lane_linearisation(speed, CAR.wheelbase)
        c = np.array([[1.0, 0.0], [0.0, speed], [0.0, 1.0], [0.0, 0.0]])
        d = np.array([[0.0], [0.0], [0.0], [speed / CAR.wheelbase]])
        return a, b, c, d
    raise ValueError(f"unknown plant {plant!r}; valid: {', '.join(PLANTS)}")


def wheel_servo(tyre: str = f1tenth.DEFAULT_TYRE) -> tuple:
    """(ω_n² = kp/I, 2ζω_n = kv/I) of the front wheels' position servos, read from the compiled MJCF: the wheel
    angle φ_w follows φ_ref by φ̈_w = ω_n²·(φ_ref − φ_w) − 2ζω_n·φ̇_w (I the hinge's inertia, armature included)."""
    model = f1tenth.car_physics(None, tyre).model
    actuator, joint = model.name2id("steer_left", "actuator"), model.name2id("steer_front_left", "joint")
    inertia = float(model.dof_M0[model.jnt_dofadr[joint]])
    kp, kv = float(model.actuator_gainprm[actuator, 0]), -float(model.actuator_biasprm[actuator, 2])
    return kp / inertia, kv / inertia


def servo_loop(speed: float, plant: str = "single-track", action: str = "rate", servo=None):
    """Discrete (A_z, B_z, C_z) per control step on z = (plant state, φ_w, φ̇_w, φ_ref), input as the task gives it
    (``rate``: u = φ̇ in rad/s; ``target``: φ in rad), output y = C_z·z = (e_y, ė_y, e_ψ, ė_ψ). `servo`:
    `wheel_servo`'s pair (default: the slip car's)."""
    if action not in ACTIONS:
        raise ValueError(f"unknown action {action!r}; valid: {', '.join(ACTIONS)}")
    a, b, c, d = lane_plant(speed, plant)
    stiffness, damping = wheel_servo() if servo is None else servo
    n = len(a)
    # the plant driven by the wheel angle, and the wheels by φ_ref (held over the step)
    a_w = np.zeros((n + 2, n + 2))
    a_w[:n, :n], a_w[:n, n:n + 1] = a, b
    a_w[n, n + 1] = 1.0
    a_w[n + 1, n], a_w[n + 1, n + 1] = -stiffness, -damping
    b_w = np.zeros((n + 2, 1))
    b_w[n + 1] = stiffness
    ad, bd = zero_order_hold(a_w, b_w, TAU)
    a_z, b_z = np.zeros((n + 3, n + 3)), np.zeros((n + 3, 1))
    a_z[:n + 2, :n + 2] = ad
    if action == "rate":   # φ_ref over step k is φ_ref(k) + τ·u(k), and that is the new φ_ref
        a_z[:n + 2, n + 2:], a_z[n + 2, n + 2] = bd, 1.0
        b_z[:n + 2], b_z[n + 2] = bd * TAU, TAU
    else:                  # φ_ref over step k is the target, and that is the new φ_ref
        b_z[:n + 2], b_z[n + 2] = bd, 1.0
    return a_z, b_z, np.hstack([c, d, np.zeros((4, 2))])


def model_step_jacobian(speed: float, action: str = "rate"):
    """The single-track servo loop in `mujoco_step_jacobian`'s coordinates: rows (e_y, ė_y, e_ψ, ė_ψ, φ_w), columns
    the four lane states, then φ (the wheels and, for the rate, φ_ref with them), and the input."""
    a_z, b_z, _ = servo_loop(speed, "single-track", action)
    rows = [0, 1, 2, 3, 4]
    phi = np.zeros(7)
    phi[4] = 1.0
    if action == "rate":
        phi[6] = 1.0
    columns = np.column_stack([np.eye(7)[:, :4], phi])
    return a_z[rows] @ columns, b_z[rows]


def closed_loop(speed, gain, plant="single-track", action="rate"):
    """A_z + B_z·K·C_z for the linear policy u = K·y on the lane observation y (K: 4 values)."""
    a_z, b_z, c_z = servo_loop(speed, plant, action)
    return a_z + b_z @ (np.asarray(gain, float).reshape(1, 4) @ c_z)


def continuous_eigenvalues(a_discrete, tau=TAU) -> np.ndarray:
    """log(λ_d)/τ: a discrete map is stable when every real part is below 0 (|λ_d| < 1)."""
    values = np.linalg.eigvals(a_discrete).astype(complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(values) / tau  # λ_d = 0 (a pure delay) gives −inf


def high_gain_limit(speed, gain, plant="single-track", action="rate") -> tuple:
    """The loop u = k·K·y as k → ∞ (the relay or the saturating high-gain policy on the switching line K·y = 0):
    (the fast eigenvalue's sign, K·C_z·B_z: negative chatters about the line, positive runs from it; the slow
    modes, the zeros of K·C_z(zI − A_z)⁻¹B_z as continuous eigenvalues log(z)/τ). All but one closed-loop
    eigenvalue tend to those zeros, the last to k·K·C_z·B_z."""
    from scipy.linalg import eigvals

    a_z, b_z, c_z = servo_loop(speed, plant, action)
    row = np.asarray(gain, float).reshape(1, 4) @ c_z
    n = len(a_z)
    pencil = np.block([[a_z, b_z], [row, np.zeros((1, 1))]])
    weight = np.zeros((n + 1, n + 1))
    weight[:n, :n] = np.eye(n)
    zeros = eigvals(pencil, weight)
    zeros = zeros[np.isfinite(zeros)]
    with np.errstate(divide="ignore", invalid="ignore"):
        return float((row @ b_z).item()), np.log(zeros.astype(complex)) / TAU


# --- the simulator's own step -------------------------------------------------------------------------------------

SETTLE = 0.5  # s of straight driving before the operating point (the suspension and tyres settle)


def _rotate_heading(quaternion, angle):
    """(w, x, y, z) turned about the world z axis by `angle`."""
    w, x, y, z = quaternion
    c, s = math.cos(angle / 2), math.sin(angle / 2)
    return np.array((c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w))


def _step_from(env, settle_steps, perturbation, steer_held, command):
    """The lane outputs and φ one control step after `perturbation` of the settled car (see mujoco_step_jacobian)."""
    env.reset()
    for _ in range(settle_steps):
        env.step(np.zeros(2))
    physics = env.physics
    qpos, qvel = physics.data.qpos, physics.data.qvel
    e_y, e_y_dot, e_psi, e_psi_dot = perturbation
    qpos[1] += e_y
    qvel[1] += e_y_dot        # the lane is the +x axis: ė_y is the world y velocity (at a fixed heading: a sideslip)
    qpos[3:7] = _rotate_heading(qpos[3:7].copy(), e_psi)
    qvel[5] += e_psi_dot      # the body z rate, vertical here
    steer_qpos = [physics.model.jnt_qposadr[physics.model.name2id(f"steer_front_{s}", "joint")] for s in ("left", "right")]
    qpos[steer_qpos] = ackermann_angles(steer_held, CAR)
    env.step(np.array((0.0, command)))
    _, y, theta, _, vy, yaw_rate = physics.planar_state()
    return np.array((y, vy, theta, yaw_rate, physics.steer_angle()))


def mujoco_step_jacobian(speed=2.0, tyre=f1tenth.DEFAULT_TYRE, action="rate", h=1e-3):
    """The MJCF car's control step differentiated at straight driving: (J_z, J_u) with z = (e_y, ė_y, e_ψ, ė_ψ, φ)
    the lane outputs and the wheels' φ, and u the task's input (``rate``: φ̇; ``target``: φ), by centred
    differences of size `h` (in each coordinate's unit; `h`/τ for the rate) through `f1tenth.drive`'s own step at 50 Hz.

    A φ perturbation turns the front wheels to it and commands it held (rate 0; or the target φ); the car's yaw rate
    and sideslip are not reset to the kinematic ones, so each column is a state of the 5-state map."""
    if action not in ACTIONS:
        raise ValueError(f"unknown action {action!r}; valid: {', '.join(ACTIONS)}")
    env = f1tenth.drive(initial_speed=speed, tyre=tyre, control_timestep=TAU)
    settle = round(SETTLE / TAU)
    j_z = np.zeros((5, 5))
    for i in range(5):
        columns = []
        for sign in (1.0, -1.0):
            p = np.zeros(5)
            p[i] = sign * h
            held = p[4]
            command = held if action == "rate" else 0.0  # rate: the command holds φ_ref; target: a zero target
            columns.append(_step_from(env, settle, p[:4], held, command))
        j_z[:, i] = (columns[0] - columns[1]) / (2 * h)
    forward = _step_from(env, settle, np.zeros(4), 0.0, h)
    backward = _step_from(env, settle, np.zeros(4), 0.0, -h)
    scale = h / TAU if action == "rate" else h  # a command of h from φ_ref = 0 is a rate of h/τ
    j_u = ((forward - backward) / (2 * scale)).reshape(5, 1)
    return j_z, j_u
