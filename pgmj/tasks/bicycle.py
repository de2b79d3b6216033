"""Domain ``bicycle``: the reference equations of the car as training worlds, beside the MuJoCo car.

The tasks are the MuJoCo car's own classes (`pgmj.tasks.f1tenth.Lane`, `pgmj.tasks.race.Race`): the same
observation, action, reward, termination, track, servo rate limit (3.2 rad/s, `CarTask`) and 50 Hz control.
Only the physics differs: `BicyclePhysics` integrates one of `MODELS` with RK4 at the MuJoCo car's 2.5 ms step
and gives the same named readings and commands (``planar_state``, ``speed``, ``steer_angle``, ``place``,
``command``). ``task_kwargs={"model": NAME}`` picks the model:

| model | equations (`pgmj.reference.bicycle`)                                | state                       |
|-------|---------------------------------------------------------------------|-----------------------------|
| ``ks``| the seed's kinematic bicycle: ẋ = s cos θ, ẏ = s sin θ, θ̇ = s tan φ / L, ṡ = a | rear axle (x, y, θ, s); φ the servo's reference |
| ``st``| the single-track model (CommonRoad; f1tenth_gym's ``vehicle_dynamics_st``), linear tyres without a friction cap | CoG (x, y, δ, v, ψ, ψ̇, β); δ driven toward the servo's reference at ≤ 3.2 rad/s |
| ``stl``| the single track at the limit (`pgmj.reference.single_track`, law ``"linear"``): ST's axles and C_α, each axle's force clipped to the friction ellipse's room, load transfer from the previous substep's a_x, the car's drive (feed-forward m·a on both axles, rear speed servo k_v·(s_ref − v_x) toward the task's reference) | CoG (x, y, ψ, v_x, v_y, r, s_ref), then δ (toward the servo's reference by ≤ 3.2 rad/s·dt a substep, held over it) and a_x |

``st`` is a reference below about 0.4·μ·g only: at full lock its lateral acceleration grows as v² (27 m/s² at 5 m/s,
2.7·μ·g), where ``stl``'s levels off at 9.4–9.7 m/s² (0.92–0.94·μ·g) and the car spins from about 2.9 m/s
(tests/test_bicycle_saturating.py). ``ks`` and ``st`` integrate a, limited at the car's speed each substep; ``stl``
takes a and the speed reference as the task gives them to the MuJoCo car's motors (`BicyclePhysics.command`).

One more model is one more entry of `MODELS`: a class with ``size``, ``speed_servo``, ``place``, ``step``, ``planar``
and ``steer_angle`` as below (and ``with_speed_reference`` where ``speed_servo``), on a state that is a tuple of plain
floats (`pgmj.reference.bicycle.rk4_floats`: the batch equations' arithmetic, bit for bit for ks and st, to 1e-12 for
stl's `pgmj.reference.single_track.saturating_rates`, at a tenth to a twentieth of their cost a step;
``scripts/bench_env.py``). Tasks: ``lane``, ``lane_continuous`` and ``race``, with their ``task_kwargs``.
The episode ends with discount 0 if the state stops being finite (`BicycleEnvironment`).
"""

import contextlib
import math

import mujoco
import numpy as np
from dm_control.rl import control
from dm_control.utils import containers

from pgmj.reference import bicycle as equations, single_track
from pgmj.tasks import base as pgmj_base, f1tenth
from pgmj.tasks.race import RACE_TIME_LIMIT, Race

SUITE = containers.TaggedTasks()
CAR = f1tenth.CAR
DEFAULT_MODEL = "st"


class Kinematic:
    """The seed's kinematic bicycle, rear-axle state (x, y, θ, s); the steering is the servo's reference φ."""

    size = 4
    speed_servo = False  # the speed is the integral of a, limited at the car's speed (`BicyclePhysics.step`)

    @staticmethod
    def place(x, y, theta, speed, steer):
        return float(x), float(y), float(theta), float(speed)

    @staticmethod
    def step(state, steer, accel, dt):
        return equations.rk4_floats(equations.kinematic_rates, state, dt, accel, steer, CAR)

    @staticmethod
    def planar(state, steer):
        x, y, theta, s = state
        return x, y, theta, s * math.cos(theta), s * math.sin(theta), s * math.tan(steer) / CAR.wheelbase

    @staticmethod
    def steer_angle(state, steer):
        return steer


class SingleTrack:
    """The single-track model, CoG state (x, y, δ, v, ψ, ψ̇, β); δ follows the servo's reference at its rate."""

    size = 7
    speed_servo = False

    @staticmethod
    def place(x, y, theta, speed, steer):
        state = equations.single_track_from_rear_axle((x, y, theta, speed), steer)
        state[3] = speed / math.cos(state[6])  # rolling without slip, the CoG moves faster than the rear axle
        return tuple(state.tolist())

    @staticmethod
    def step(state, steer, accel, dt):
        """The rate that brings δ to the reference within the step, at most steer_rate_max, held over the step
        (`pgmj.reference.bicycle.simulate_single_track`'s rule)."""
        rate = min(max((steer - state[2]) / dt, -CAR.steer_rate_max), CAR.steer_rate_max)
        return equations.rk4_floats(equations.single_track_rates, state, dt, rate, accel, CAR)

    @staticmethod
    def planar(state, steer):
        """The rear axle's (x, y, θ, ẋ, ẏ, θ̇): the CoG's velocity v(cos(ψ+β), sin(ψ+β)) plus ψ̇ẑ × (−lr ê_ψ)."""
        x, y, delta, v, psi, r, beta = state
        if abs(v) < equations.KINEMATIC_SWITCH:  # the model's kinematic branch: β = 0, ψ̇ = v tan δ / L
            beta, r = 0.0, v * math.tan(delta) / CAR.wheelbase
        c, s = math.cos(psi), math.sin(psi)
        return (x - CAR.lr * c, y - CAR.lr * s, psi, v * math.cos(psi + beta) + r * CAR.lr * s,
                v * math.sin(psi + beta) - r * CAR.lr * c, r)

    @staticmethod
    def steer_angle(state, steer):
        return state[2]


class SaturatingSingleTrack:
    """The single track at the limit (`pgmj.reference.single_track`, the ``"linear"`` law): CoG state
    (x, y, ψ, v_x, v_y, r, s_ref) and two carried values, the steering angle δ and the load transfer's a_x.

    Each substep, `pgmj.reference.single_track.simulate`'s rules: δ moves toward the servo's reference by at most
    steer_rate_max·dt (`pgmj.reference.bicycle.steer_rate_step`) and is held over the substep; a_x = v̇_x − v_y·r at
    the substep's start sets the next substep's axle loads. The drive is the MuJoCo car's: the feed-forward a as the
    task applies it (no second limit here) and the rear speed servo k_v·(s_ref − v_x) toward the task's reference
    (`speed_servo`, `BicyclePhysics.step`)."""

    size = 9
    speed_servo = True  # the drive takes the task's speed reference (`BicyclePhysics.command`)

    @staticmethod
    def place(x, y, theta, speed, steer):
        """Rolling without slip on the kinematic circle of `steer` (`pgmj.reference.single_track.from_rear_axle`)."""
        state = single_track.from_rear_axle((x, y, theta, speed), steer, CAR)
        return (*state.tolist(), float(steer), 0.0)

    @staticmethod
    def with_speed_reference(state, speed_ref):
        return (*state[:6], speed_ref, *state[7:])

    @staticmethod
    def step(state, steer, accel, dt):
        delta = equations.steer_rate_step(state[7], steer, dt, CAR)
        body, start = equations.rk4_floats_from(single_track.saturating_rates, state[:7], dt, accel, delta, state[8],
                                                CAR)
        return (*body, delta, start[3] - state[4] * state[5])

    @staticmethod
    def planar(state, steer):
        """The rear axle's (x, y, θ, ẋ, ẏ, θ̇): its body-frame velocity is (v_x, v_y − l_r·r)."""
        x, y, psi, vx, vy, r = state[:6]
        c, s = math.cos(psi), math.sin(psi)
        vy_rear = vy - CAR.lr * r
        return x - CAR.lr * c, y - CAR.lr * s, psi, vx * c - vy_rear * s, vx * s + vy_rear * c, r

    @staticmethod
    def steer_angle(state, steer):
        return state[7]


MODELS = {"ks": Kinematic, "st": SingleTrack, "stl": SaturatingSingleTrack}


class BicyclePhysics(control.Physics):
    """A reference model stepped by RK4 at the MuJoCo car's physics step, with the car's readings and commands."""

    def __init__(self, model: str = DEFAULT_MODEL, timestep: float = CAR.timestep):
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        self.model, self._equations, self._timestep = model, MODELS[model], float(timestep)
        self.track, self._posed = None, None  # the task's track, where the frames pose the MuJoCo car (`posed`)
        self.reset()

    # --- dm_control's Physics ---------------------------------------------
    def step(self, n_sub_steps=1):
        eq, dt, state, steer, command = self._equations, self._timestep, self._state, self._steer, self._accel
        if eq.speed_servo and self._speed_ref is not None:
            # a new command: s_ref from its mid-step value, so that ṡ_ref = a over these substeps (the task's ramp,
            # `pgmj.tasks.f1tenth.servo_references`) passes through it halfway
            state = eq.with_speed_reference(state, self._speed_ref - 0.5 * command * n_sub_steps * dt)
            self._speed_ref = None
        for _ in range(n_sub_steps):
            try:
                if eq.speed_servo:  # the car's drive: a as the task limited it, at its reference speed
                    accel = command
                else:
                    _, _, theta, vx, vy, _ = eq.planar(state, steer)
                    accel = equations.limit_accel(vx * math.cos(theta) + vy * math.sin(theta), command, CAR)
                state = eq.step(state, steer, accel, dt)
            except (ValueError, OverflowError, ZeroDivisionError):  # math's domain errors, where numpy gave NaN
                state = (math.nan,) * eq.size
            self._time += dt
        # a blow-up (an inf too, which math's functions refuse) reads as NaN: `BicycleEnvironment` ends the episode
        self._state = state if all(map(math.isfinite, state)) else (math.nan,) * eq.size

    def time(self):
        return self._time

    def timestep(self):
        return self._timestep

    def reset(self):
        self._state = (0.0,) * self._equations.size
        self._steer = self._accel = self._time = 0.0
        self._speed_ref = None  # the last command's, until a step takes it (models with a speed servo)

    def after_reset(self):
        pass

    @contextlib.contextmanager
    def reset_context(self):
        self.reset()
        yield self
        self.after_reset()

    def free(self):
        """Nothing to free (Shimmy's close calls it on MuJoCo's Physics)."""

    def finite(self) -> bool:
        return all(math.isfinite(q) for q in self._state)

    def posed(self) -> f1tenth.Physics:
        """The MuJoCo car on the task's track, posed at this model's state (rear-axle pose, speed and steering),
        its kinematics computed: what a frame of a reference world shows (`render`, ``pgmj video``)."""
        if self._posed is None:
            self._posed = f1tenth.car_physics(self.track)
        x, y, theta = self.rear_axle_pose().tolist()
        self._posed.place(x, y, theta, self.speed(), self.steer_angle())
        mujoco.mj_forward(self._posed.model.ptr, self._posed.data.ptr)
        return self._posed

    def render(self, *args, **kwargs) -> np.ndarray:
        """dm_control's ``Physics.render`` of the MuJoCo car `posed` at this model's state."""
        return self.posed().render(*args, **kwargs)

    # --- the car's readings and commands (`pgmj.tasks.f1tenth.Physics`'s names) ---
    def planar_state(self) -> tuple:
        return tuple(self._equations.planar(self._state, self._steer))

    def rear_axle_pose(self) -> np.ndarray:
        return np.array(self.planar_state()[:3])

    def speed(self) -> float:
        _, _, theta, vx, vy, _ = self.planar_state()
        return vx * math.cos(theta) + vy * math.sin(theta)

    def steer_angle(self) -> float:
        return float(self._equations.steer_angle(self._state, self._steer))

    def place(self, x, y, theta, speed, steer):
        self._state = self._equations.place(x, y, theta, speed, steer)
        self._steer, self._accel, self._speed_ref = float(steer), 0.0, None

    def command(self, steer_ref: float, accel: float, speed_ref: float):
        """The servo's reference φ, the acceleration and the drive servo's mid-step reference speed (the MuJoCo
        car's, `pgmj.tasks.f1tenth.servo_references`): ``stl`` drives toward it, ``ks`` and ``st`` have no use for
        it (their speed is the integral of a)."""
        self._steer, self._accel, self._speed_ref = float(steer_ref), float(accel), float(speed_ref)


class BicycleEnvironment(pgmj_base.TransitionSteps, control.Environment):
    """dm_control's Environment over the equations, with pgmj's order at the end of a step (termination before
    the time limit) and its blow-up rule: a state that stops being finite ends the episode with discount 0,
    reward 0 and the last finite observation (`pgmj.tasks.base.Environment`)."""

    def reset(self):
        timestep = super().reset()
        self._last_observation = timestep.observation
        return timestep

    def transition(self, action):
        """One control step: (reward, discount, observation), as `pgmj.tasks.base.Environment.transition`."""
        task, physics = self._task, self._physics
        task.before_step(action, physics)
        physics.step(self._n_sub_steps)
        self._step_count += 1
        if not physics.finite():
            return 0.0, 0.0, self._last_observation
        return self._outcome(task, physics)


def _environment(task, model, time_limit, environment_kwargs):
    physics = BicyclePhysics(model)
    physics.track = task.track  # drawn under the posed MuJoCo car
    return BicycleEnvironment(physics, task, time_limit=time_limit, control_timestep=task.control_timestep,
                              **(environment_kwargs or {}))


@SUITE.add("equations")
def lane(time_limit=f1tenth.LANE_STEPS * f1tenth.LANE_CONTROL_TIMESTEP, random=None, environment_kwargs=None,
         model=DEFAULT_MODEL, **task_kwargs):
    """`f1tenth/lane` on a reference model: full-left / full-right steering, 500 steps at 50 Hz."""
    return _environment(f1tenth.Lane(random=random, **task_kwargs), model, time_limit, environment_kwargs)


@SUITE.add("equations")
def lane_continuous(time_limit=f1tenth.LANE_STEPS * f1tenth.LANE_CONTROL_TIMESTEP, random=None,
                    environment_kwargs=None, model=DEFAULT_MODEL, **task_kwargs):
    """`f1tenth/lane_continuous` on a reference model."""
    return _environment(f1tenth.Lane(continuous=True, random=random, **task_kwargs), model, time_limit,
                        environment_kwargs)


@SUITE.add("equations")
def race(time_limit=RACE_TIME_LIMIT, random=None, environment_kwargs=None, model=DEFAULT_MODEL, **task_kwargs):
    """`f1tenth/race` on a reference model (no ``lidar``: the equations have no walls to cast rays at)."""
    if task_kwargs.get("lidar"):
        raise ValueError("lidar needs the MuJoCo car (f1tenth/race): the bicycle models have no scene to cast rays in")
    return _environment(Race(random=random, **task_kwargs), model, time_limit, environment_kwargs)
