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
and ``steer_angle`` as below (and ``with_speed_reference`` where ``speed_servo``), on the states of N envs, one row a
variable: (size, N), each row contiguous. Each model's equations are one numba-jitted function of `pgmj.reference`
over the rows of states (N, size), here handed the (size, N) states' transposed view (`by_rows`), integrated by its one
RK4 (`pgmj.reference.rk4.rk4_step`); one env is N = 1 of the same code (a microsecond a call, not numpy's
per-call overhead: one env of each world steps 3-10× faster than when the equations were numpy over arrays), and
`BicyclePhysics` steps the N envs of a batch (`pgmj.tasks.vector.EnvBatch`) in one call. Tasks: ``lane``,
``lane_continuous`` and ``race``, with their ``task_kwargs``. The episode ends with discount 0, reward 0 and a
`PhysicsBlowupWarning` if the state stops being finite (`BicycleEnvironment`: the MuJoCo car's rule, one home in
`pgmj.tasks.base.blowup`).
"""

import contextlib
import math

import mujoco
import numpy as np
from dm_control.rl import control
from dm_control.utils import containers

from pgmj.reference import bicycle as equations, single_track
from pgmj.reference.rk4 import rk4_step
from pgmj.tasks import base as pgmj_base, f1tenth
from pgmj.tasks.race import Race

SUITE = containers.TaggedTasks()
CAR = f1tenth.CAR
DEFAULT_MODEL = "st"


def by_rows(rates, *parameters):
    """A `pgmj.reference` model's jitted rates of states (N, size) as rates of states (size, N), each row contiguous
    (so that the RK4's numpy sums see every variable as one contiguous array, whatever N is); inputs (N,)."""
    def rates_by_rows(state, *inputs):
        return np.ascontiguousarray(rates(state.T, *inputs, *parameters).T)
    return rates_by_rows


class Kinematic:
    """The seed's kinematic bicycle, rear-axle state (x, y, θ, s); the steering is the servo's reference φ."""

    size = 4
    speed_servo = False  # the speed is the integral of a, limited at the car's speed (`BicyclePhysics.step`)
    rates = staticmethod(by_rows(equations.kinematic_rates, CAR.wheelbase))

    @staticmethod
    def place(x, y, theta, speed, steer):
        return np.array((x, y, theta, speed), dtype=float)

    @classmethod
    def step(cls, state, steer, accel, dt):
        return rk4_step(cls.rates, state, dt, accel, steer)

    @staticmethod
    def planar(state, steer):
        x, y, theta, s = state
        return x, y, theta, s * np.cos(theta), s * np.sin(theta), s * np.tan(steer) / CAR.wheelbase

    @staticmethod
    def steer_angle(state, steer):
        return steer


class SingleTrack:
    """The single-track model, CoG state (x, y, δ, v, ψ, ψ̇, β); δ follows the servo's reference at its rate."""

    size = 7
    speed_servo = False
    rates = staticmethod(by_rows(equations.single_track_rates, *equations.single_track_constants(CAR)))

    @staticmethod
    def place(x, y, theta, speed, steer):
        state = equations.single_track_from_rear_axle((x, y, theta, speed), steer)
        state[3] = speed / math.cos(state[6])  # rolling without slip, the CoG moves faster than the rear axle
        return state

    @classmethod
    def step(cls, state, steer, accel, dt):
        """The rate that brings δ to the reference within the step, at most steer_rate_max, held over the step
        (`pgmj.reference.bicycle.simulate_single_track`'s rule)."""
        rate = np.clip((steer - state[2]) / dt, -CAR.steer_rate_max, CAR.steer_rate_max)
        return rk4_step(cls.rates, state, dt, rate, accel)

    @staticmethod
    def planar(state, steer):
        """The rear axle's (x, y, θ, ẋ, ẏ, θ̇): the CoG's velocity v(cos(ψ+β), sin(ψ+β)) plus ψ̇ẑ × (−lr ê_ψ)."""
        x, y, delta, v, psi, r, beta = state
        kinematic = np.abs(v) < equations.KINEMATIC_SWITCH  # the model's kinematic branch: β = 0, ψ̇ = v tan δ / L
        beta = np.where(kinematic, 0.0, beta)
        r = np.where(kinematic, v * np.tan(delta) / CAR.wheelbase, r)
        c, s = np.cos(psi), np.sin(psi)
        return (x - CAR.lr * c, y - CAR.lr * s, psi, v * np.cos(psi + beta) + r * CAR.lr * s,
                v * np.sin(psi + beta) - r * CAR.lr * c, r)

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

    rates = staticmethod(by_rows(single_track.rates, False, *single_track.constants(CAR)))  # the linear law

    @staticmethod
    def place(x, y, theta, speed, steer):
        """Rolling without slip on the kinematic circle of `steer` (`pgmj.reference.single_track.from_rear_axle`)."""
        state = single_track.from_rear_axle((x, y, theta, speed), steer, CAR)
        return np.array((*state.tolist(), float(steer), 0.0))

    @staticmethod
    def with_speed_reference(state, speed_ref):
        state[6] = speed_ref

    @classmethod
    def step(cls, state, steer, accel, dt):
        delta = equations.steer_rate_step(state[7], steer, dt, CAR)
        body = np.ascontiguousarray(state[:7])
        start = cls.rates(body, accel, delta, state[8])
        body = rk4_step(cls.rates, body, dt, accel, delta, state[8], k1=start)
        return np.concatenate((body, delta[None], (start[3] - state[4] * state[5])[None]))

    @staticmethod
    def planar(state, steer):
        """The rear axle's (x, y, θ, ẋ, ẏ, θ̇): its body-frame velocity is (v_x, v_y − l_r·r)."""
        x, y, psi, vx, vy, r = state[:6]
        c, s = np.cos(psi), np.sin(psi)
        vy_rear = vy - CAR.lr * r
        return x - CAR.lr * c, y - CAR.lr * s, psi, vx * c - vy_rear * s, vx * s + vy_rear * c, r

    @staticmethod
    def steer_angle(state, steer):
        return state[7]


MODELS = {"ks": Kinematic, "st": SingleTrack, "stl": SaturatingSingleTrack}


class BicyclePhysics:
    """N envs of a reference model, each stepped by RK4 at the MuJoCo car's physics step: states (size, N), the
    servo's reference φ, a and the pending speed reference (N,) each. `env(i)` is env i's `BicycleEnvPhysics`
    (dm_control's Physics with the car's readings and commands); `step(n_sub_steps, rows)` steps the envs `rows`
    in one call; the readings of a stepped env are computed for all of them at once (`planar`)."""

    def __init__(self, model: str = DEFAULT_MODEL, num_envs: int = 1, timestep: float = CAR.timestep):
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        self.model, self.equations, self.timestep = model, MODELS[model], float(timestep)
        self.num_envs = int(num_envs)
        self.state = np.zeros((self.equations.size, self.num_envs))
        self.steer, self.accel = np.zeros(self.num_envs), np.zeros(self.num_envs)
        self.speed_ref = np.full(self.num_envs, math.nan)  # the last command's, until a step takes it (NaN: none)
        self.time = np.zeros(self.num_envs)
        self.planar = np.zeros((6, self.num_envs))  # each env's rear-axle (x, y, θ, ẋ, ẏ, θ̇)
        self.steer_angles = np.zeros(self.num_envs)

    def env(self, i: int) -> "BicycleEnvPhysics":
        return BicycleEnvPhysics(self, i)

    def read(self, rows):
        """The readings of the envs `rows`, from their states."""
        state, steer = self.state[:, rows], self.steer[rows]
        with np.errstate(all="ignore"):
            self.planar[:, rows] = np.asarray(self.equations.planar(state, steer), dtype=float)
            self.steer_angles[rows] = self.equations.steer_angle(state, steer)

    def step(self, n_sub_steps: int, rows) -> None:
        eq, dt = self.equations, self.timestep
        rows = np.asarray(rows, dtype=np.intp)
        state, steer, command = self.state[:, rows], self.steer[rows], self.accel[rows]
        with np.errstate(all="ignore"):  # a blow-up reads as NaN: `BicycleEnvironment` ends that episode
            if eq.speed_servo:
                # a new command: s_ref from its mid-step value, so that ṡ_ref = a over these substeps (the task's
                # ramp, `pgmj.tasks.f1tenth.servo_references`) passes through it halfway
                pending = self.speed_ref[rows]
                new = ~np.isnan(pending)
                eq.with_speed_reference(state, np.where(new, pending - 0.5 * command * n_sub_steps * dt, state[6]))
                self.speed_ref[rows] = math.nan
            for _ in range(n_sub_steps):
                if eq.speed_servo:  # the car's drive: a as the task limited it, at its reference speed
                    accel = command
                else:
                    _, _, theta, vx, vy, _ = eq.planar(state, steer)
                    accel = equations.limit_accel(vx * np.cos(theta) + vy * np.sin(theta), command, CAR)
                state = eq.step(state, steer, accel, dt)
        self.state[:, rows] = np.where(np.isfinite(state).all(axis=0), state, math.nan)
        self.time[rows] += n_sub_steps * dt  # the substeps' time, as dt added once a substep
        self.read(rows)


class BicycleEnvPhysics(control.Physics):
    """Env i of a `BicyclePhysics`, with the MuJoCo car's named readings and commands (`pgmj.tasks.f1tenth`)."""

    def __init__(self, batch: BicyclePhysics, i: int):
        self.batch, self.i = batch, i
        self.model = batch.model
        self.track, self.paint, self._posed = None, True, None  # the task's track, where the frames pose the MuJoCo car (`posed`)
        self.reset()

    # --- dm_control's Physics ---------------------------------------------
    def step(self, n_sub_steps=1):
        self.batch.step(n_sub_steps, [self.i])

    def time(self):
        return float(self.batch.time[self.i])

    def timestep(self):
        return self.batch.timestep

    def reset(self):
        batch, i = self.batch, self.i
        batch.state[:, i] = 0.0
        batch.steer[i] = batch.accel[i] = batch.time[i] = 0.0
        batch.speed_ref[i] = math.nan
        batch.read([i])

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
        return bool(np.isfinite(self.batch.state[:, self.i]).all())

    def posed(self) -> f1tenth.Physics:
        """The MuJoCo car on the task's track, posed at this model's state (rear-axle pose, speed and steering),
        its kinematics computed: what a frame of a reference world shows (`render`, ``pgmj video``). Unpainted
        where the task draws a train track at each reset (``track="train"``: the task's scene decoration draws that
        episode's edges), as the MuJoCo race's own train model is."""
        if self._posed is None:
            self._posed = f1tenth.car_physics(self.track, paint=self.paint)
        x, y, theta = self.rear_axle_pose().tolist()
        self._posed.place(x, y, theta, self.speed(), self.steer_angle())
        mujoco.mj_forward(self._posed.model.ptr, self._posed.data.ptr)
        return self._posed

    def render(self, *args, **kwargs) -> np.ndarray:
        """dm_control's ``Physics.render`` of the MuJoCo car `posed` at this model's state."""
        return self.posed().render(*args, **kwargs)

    # --- the car's readings and commands (`pgmj.tasks.f1tenth.Physics`'s names) ---
    def planar_state(self) -> tuple:
        return tuple(self.batch.planar[:, self.i].tolist())

    def rear_axle_pose(self) -> np.ndarray:
        return self.batch.planar[:3, self.i].copy()

    def speed(self) -> float:
        _, _, theta, vx, vy, _ = self.planar_state()
        return vx * math.cos(theta) + vy * math.sin(theta)

    def steer_angle(self) -> float:
        return float(self.batch.steer_angles[self.i])

    def place(self, x, y, theta, speed, steer):
        batch, i = self.batch, self.i
        batch.state[:, i] = batch.equations.place(x, y, theta, speed, steer)
        batch.steer[i], batch.accel[i], batch.speed_ref[i] = float(steer), 0.0, math.nan
        batch.read([i])

    def command(self, steer_ref: float, accel: float, speed_ref: float):
        """The servo's reference φ, the acceleration and the drive servo's mid-step reference speed (the MuJoCo
        car's, `pgmj.tasks.f1tenth.servo_references`): ``stl`` drives toward it, ``ks`` and ``st`` have no use for
        it (their speed is the integral of a)."""
        batch, i = self.batch, self.i
        batch.steer[i], batch.accel[i], batch.speed_ref[i] = float(steer_ref), float(accel), float(speed_ref)


class BicycleEnvironment(pgmj_base.TransitionSteps, control.Environment):
    """dm_control's Environment over the equations, with pgmj's order at the end of a step (termination before
    the time limit) and its blow-up rule: a state that stops being finite ends the episode with discount 0,
    reward 0 and the last finite observation, with a `PhysicsBlowupWarning` (`pgmj.tasks.base.blowup`, the MuJoCo
    car's rule). Its physics is one env of a `BicyclePhysics`: `pgmj.tasks.vector.EnvBatch` steps N of them as one
    batch (`command`, then the batch's step, then `outcome`)."""

    def reset(self):
        timestep = super().reset()
        self._last_observation = timestep.observation
        return timestep

    def command(self, action):
        """The first half of `transition`: the task's action to the physics' commands (ValueError if bad)."""
        self._task.before_step(action, self._physics)

    def outcome(self):
        """The second half of `transition`, once the physics stepped: (reward, discount, observation)."""
        self._step_count += 1
        physics = self._physics
        if not physics.finite():
            return pgmj_base.blowup(self._last_observation, f"{type(self._task).__name__} on the {physics.model} "
                                    f"equations (env {physics.i})", physics.time(), stacklevel=4)
        return self._outcome(self._task, physics)

    def transition(self, action):
        """One control step: (reward, discount, observation), as `pgmj.tasks.base.Environment.transition`."""
        self.command(action)
        self._physics.step(self._n_sub_steps)
        return self.outcome()


def _environment(task, model, time_limit, environment_kwargs, physics=None):
    if physics is None:
        physics = BicyclePhysics(model).env(0)
    elif not isinstance(physics, BicycleEnvPhysics) or physics.model != model:
        raise ValueError(f"physics must be an env of a BicyclePhysics of model {model!r}, got {physics!r}")
    physics.track = task.track  # drawn under the posed MuJoCo car...
    physics.paint = not getattr(task, "draws_train_tracks", False)  # ...painted unless it changes at each reset
    return BicycleEnvironment(physics, task, time_limit=time_limit, control_timestep=task.control_timestep,
                              **(environment_kwargs or {}))


@SUITE.add("equations")
def lane(time_limit=f1tenth.LANE_STEPS * f1tenth.LANE_CONTROL_TIMESTEP, random=None, environment_kwargs=None,
         model=DEFAULT_MODEL, physics=None, **task_kwargs):
    """`f1tenth/lane` on a reference model: full-left / full-right steering, 500 steps at 50 Hz. ``physics``: env i
    of a `BicyclePhysics` of N (`pgmj.tasks.vector.EnvBatch`), else one of its own."""
    return _environment(f1tenth.Lane(random=random, **task_kwargs), model, time_limit, environment_kwargs, physics)


@SUITE.add("equations")
def lane_continuous(time_limit=f1tenth.LANE_STEPS * f1tenth.LANE_CONTROL_TIMESTEP, random=None,
                    environment_kwargs=None, model=DEFAULT_MODEL, physics=None, **task_kwargs):
    """`f1tenth/lane_continuous` on a reference model."""
    return _environment(f1tenth.Lane(continuous=True, random=random, **task_kwargs), model, time_limit,
                        environment_kwargs, physics)


@SUITE.add("equations")
def race(time_limit=None, random=None, environment_kwargs=None, model=DEFAULT_MODEL, physics=None, **task_kwargs):
    """`f1tenth/race` on a reference model (no ``lidar``: the equations have no walls to cast rays at)."""
    if task_kwargs.get("lidar"):
        raise ValueError("lidar needs the MuJoCo car (f1tenth/race): the bicycle models have no scene to cast rays in")
    task = Race(random=random, **task_kwargs)
    return _environment(task, model, task.time_limit if time_limit is None else time_limit, environment_kwargs, physics)
