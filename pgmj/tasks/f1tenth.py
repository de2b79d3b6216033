"""Domain ``f1tenth``: the F1TENTH car as a four-wheeled MJCF model (``models/f1tenth.xml``).

The car's numbers live in `pgmj.reference.vehicle.F1TENTH`, from which the XML is
generated. Every task takes ``tyre``: ``"slip"`` (the default,
``models/f1tenth_slip.xml``: cornering stiffness C_α = μ·C_S·F_z per axle,
saturating at μ·F_z) or ``"rigid"`` (``models/f1tenth.xml``: Coulomb contacts
that roll without slip until they slide). Tasks: ``drive`` (free driving by the bicycle model's inputs, for
scripted manoeuvres and validation), ``lane`` and ``lane_continuous`` (keep a
lane at constant speed: the car's analogue of cart-pole balance).

How the bicycle inputs (a, φ) drive the car, each control step of dt:

- Steering: the reference φ_ref moves toward the command at ≤ 3.2 rad/s
  (`pgmj.reference.bicycle.limit_steer_rate`'s rule); the two front-wheel position servos
  get its Ackermann angles. The reported ``steer`` is the φ recovered from
  the actual wheel angles (`pgmj.reference.vehicle.bicycle_angle`).
- Drive (one motor, four wheels; `pgmj.reference.vehicle`'s module doc): a =
  `pgmj.reference.bicycle.limit_accel(s_ref, a)` goes to the motor's feed-forward (tyre force m_eff·a, split
  front/rear by `vehicle.front_drive_share`), and the reference speed s_ref, the integral of a clipped to
  [−5, 12] m/s (``speed_cap``) and kept within ``speed_lead`` of the car (no wind-up; at a = 0 a reference
  that close to 0 is 0, so a stopped car stays stopped), to the drive shaft's speed servo as
  s_ref·`vehicle.drive_shaft_ratio`(φ_ref) (its mid-step value, so the servo does not lead the feed-forward).
- Tyre (slip car): each wheel's hinge spring is set from its own load, once a
  control step before its substeps, by the model's `pgmj.tasks.tyre.LoadFollowingTyre` (``Physics.tyre``;
  None on the rigid car), updated by the control step itself (`pgmj.tasks.base.MjStep.advance`, the single
  env's and each env's of the batch), not by `Physics.command`.

Lane action convention (one home: `LANE_STEER_BY_ACTION`): action 0 steers full
left (φ = +0.4189 rad), action 1 full right. This mirrors cart-pole's 0 = push
toward −x, 1 = toward +x in the sense the paper's analogy needs: the action
that raises the pole angle θ (0) is the one that raises the heading error
e_ψ, and a stabilising cart-pole policy, whose gains on (x, ẋ, θ, θ̇) all
choose action 1 when positive, reads the lane state (e_y, ė_y, e_ψ, ė_ψ)
with identity signs (`CARTPOLE_STATE_SIGNS`): being left of the lane, drifting
left, heading left or turning left all call for action 1 (steer right).
For ``lane_continuous`` the action is φ itself (left positive); cart-pole's
force +x corresponds to φ < 0 (`CARTPOLE_FORCE_SIGN_OF_STEER` = −1).
"""

import math

from pgmj.tasks import base as pgmj_base  # first: it prepares the headless GL backend before dm_control is imported

import numpy as np  # noqa: E402
from dm_control.mujoco import engine  # noqa: E402
from dm_control.utils import containers  # noqa: E402
from dm_env import specs  # noqa: E402

from pgmj.reference import bicycle, vehicle  # noqa: E402
from pgmj.tasks.models import model_path  # noqa: E402
from pgmj.tasks.tyre import LoadFollowingTyre  # noqa: E402
from pgmj.tasks.paint import track_meshes  # noqa: E402
from pgmj.tasks.track import Track, peanut_centreline  # noqa: E402,F401  (Track: the lane's, public here too)

SUITE = containers.TaggedTasks()

CAR = vehicle.F1TENTH
DRIVE_CONTROL_TIMESTEP = 0.01  # s: 100 Hz, f1tenth_gym's step
LANE_CONTROL_TIMESTEP = 0.02   # s: 50 Hz, as cart-pole
LANE_STEPS = 500
DRIVE_TIME_LIMIT = 20.0        # s
DEFAULT_TYRE = "slip"          # every car task's ``tyre`` (`pgmj.reference.vehicle.TYRES`): "slip" or "rigid"

# action index -> bicycle steering angle φ (rad, left positive); see the module doc
LANE_STEER_BY_ACTION = (CAR.steer_max, -CAR.steer_max)
LANE_HEADING_LIMIT = 0.5  # rad: |e_ψ| beyond it ends a lane episode (the default; also the race transfer's angle scale)
# (e_y, ė_y, e_ψ, ė_ψ) * CARTPOLE_STATE_SIGNS reads as cart-pole's (x, ẋ, θ, θ̇)
CARTPOLE_STATE_SIGNS = np.array([1.0, 1.0, 1.0, 1.0])
CARTPOLE_FORCE_SIGN_OF_STEER = -1.0


def cartpole_state_from_lane_state(state):
    """The lane state (e_y, ė_y, e_ψ, ė_ψ) as cart-pole's (x, ẋ, θ, θ̇) (see the module doc)."""
    return np.asarray(state, dtype=np.float64) * CARTPOLE_STATE_SIGNS


def _heading(w, x, y, z) -> float:
    """The yaw of the unit quaternion (w, x, y, z)."""
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _yaw_rate(w, x, y, z, wx, wy, wz) -> float:
    """The world-frame yaw rate of a body at quaternion (w, x, y, z) turning at body-frame ω (wx, wy, wz)."""
    return 2 * (x * z - w * y) * wx + 2 * (y * z + w * x) * wy + (1 - 2 * (x * x + y * y)) * wz


# The car's per-step rules, each written once on Python floats: the single environment calls them through its
# Physics and tasks, and the batch (`Lane.batch_controls`, `Lane.batch_outcome`, for `pgmj.tasks.vector`) on
# each env's row, so that both give the same numbers bit for bit.

def planar_state_of(qpos, qvel) -> tuple:
    """(x, y, θ, ẋ, ẏ, θ̇) from the free joint's qpos[:7] and qvel[:6] (sequences of floats)."""
    x, y, _, w, qx, qy, qz = qpos[:7]
    vx, vy, _, wx, wy, wz = qvel[:6]
    return x, y, _heading(w, qx, qy, qz), vx, vy, _yaw_rate(w, qx, qy, qz, wx, wy, wz)


def servo_references(speed_ref: float, steer_ref: float, accel, steer, dt: float, speed=None) -> tuple:
    """One control step of the bicycle inputs (a, φ) (see the module doc): (φ_ref, the motor's a, the speed
    servo's mid-step reference speed of the car's body, the new s_ref); `Physics.command` puts it on the drive shaft
    as s_ref·`vehicle.drive_shaft_ratio`(φ_ref), a reference world takes it as it is. With the car's `speed` s, the
    new s_ref stays within
    ``speed_lead`` of it (no wind-up: the reference never runs ahead of a car that cannot follow); with a = 0, an
    s_ref within ``speed_lead`` of 0 is 0 (a stopped car stays stopped and reverses only when told)."""
    steer_ref = float(bicycle.steer_rate_step(steer_ref, steer, dt, CAR))
    accel = bicycle.limit_accel(speed_ref, float(accel), CAR)
    new_speed = min(max(speed_ref + accel * dt, CAR.speed_min), CAR.speed_cap)
    motor = (new_speed - speed_ref) / dt
    if speed is not None and accel != 0.0:
        new_speed = min(max(new_speed, speed - CAR.speed_lead), speed + CAR.speed_lead)
    if accel == 0.0 and abs(new_speed) <= CAR.speed_lead:
        new_speed = 0.0
    return steer_ref, motor, 0.5 * (speed_ref + new_speed), new_speed


def off_lane(e_y, e_psi, half_width, heading_limit):
    """The lane's termination: abs(e_y) > the lane's half width or abs(e_ψ) > the heading limit."""
    return (abs(e_y) > half_width) | (abs(e_psi) > heading_limit)


class Physics(pgmj_base.Physics):
    """Named readings and commands of the car. Angles in rad, left (counter-clockwise) positive."""

    def _reload_from_data(self, data):
        super()._reload_from_data(data)
        model, raw = self.model, self.data.ptr
        self._qpos, self._qvel, self._ctrl = raw.qpos, raw.qvel, raw.ctrl
        jnt = lambda name: model.name2id(name, "joint")
        self._steer_qpos = [int(model.jnt_qposadr[jnt(f"steer_front_{s}")]) for s in ("left", "right")]
        self._spin_qvel = [int(model.jnt_dofadr[jnt(f"spin_{w}")]) for w in CAR.wheel_positions()]
        self._steer_qvel = [int(model.jnt_dofadr[jnt(f"steer_front_{s}")]) for s in ("left", "right")]
        act = lambda name: model.name2id(name, "actuator")
        self._act_steer = (act("steer_left"), act("steer_right"))
        self._act_accel, self._act_speed = act("drive_accel"), act("drive_speed")
        # the centre differential's torque split (models from issue 29 on; None on older ones)
        names = {model.id2name(i, "actuator") for i in range(model.nu)}
        self._act_split = act("drive_split") if "drive_split" in names else None
        self._ride_height = float(model.body_pos[model.name2id("chassis", "body")][2])  # wheel centres at rest
        self.tyre = LoadFollowingTyre.of(model.ptr, raw)  # the slip car's load-following springs; None: rigid

    # --- readings (from qpos/qvel, so none lags the last substep) -------
    def rear_axle_pose(self) -> np.ndarray:
        """(x, y, θ): the rear-axle centre (the free joint's origin) and the chassis heading."""
        return np.array((self._qpos[0], self._qpos[1], self.heading()))

    def heading(self) -> float:
        """θ: the yaw of the chassis quaternion (w, x, y, z)."""
        return _heading(*self._qpos[3:7].tolist())

    def rear_axle_velocity(self) -> np.ndarray:
        """World-frame (ẋ, ẏ) of the rear-axle centre."""
        return np.array(self._qvel[0:2])

    def speed(self) -> float:
        """s: the rear axle's velocity along the heading (m/s)."""
        theta = self.heading()
        return float(self._qvel[0] * math.cos(theta) + self._qvel[1] * math.sin(theta))

    def yaw_rate(self) -> float:
        """θ̇ in the world frame: the third row of the chassis rotation times the body-frame ω."""
        return _yaw_rate(*self._qpos[3:7].tolist(), *self._qvel[3:6].tolist())

    def planar_state(self) -> tuple:
        """(x, y, θ, ẋ, ẏ, θ̇) as Python floats: `rear_axle_pose`, `rear_axle_velocity` and `yaw_rate`
        in one read of qpos and qvel (the lane's per-step observation)."""
        return planar_state_of(self._qpos[:7].tolist(), self._qvel[:6].tolist())

    def wheel_angles(self) -> tuple:
        """(δ_left, δ_right), the front wheels' steering angles."""
        return float(self._qpos[self._steer_qpos[0]]), float(self._qpos[self._steer_qpos[1]])

    def steer_angle(self) -> float:
        """The bicycle angle φ implied by the actual wheel angles."""
        return float(vehicle.bicycle_angle(*self.wheel_angles(), CAR))

    def actuators(self) -> tuple:
        """The actuator indices (steer_left, steer_right, drive_accel, drive_speed) that `command` sets."""
        return (*self._act_steer, self._act_accel, self._act_speed)

    # --- commands -------------------------------------------------------
    def command(self, steer_ref: float, accel: float, speed_ref: float):
        """The actuators' controls for φ_ref, a and the drive servo's reference speed (the module doc); the tyre
        is updated by the control step (`pgmj.tasks.base.MjStep`), not here."""
        dl, dr = vehicle.ackermann_angles(steer_ref, CAR)
        ctrl = self._ctrl
        ctrl[self._act_steer[0]], ctrl[self._act_steer[1]] = dl, dr
        ctrl[self._act_accel] = accel
        ctrl[self._act_speed] = speed_ref * vehicle.drive_shaft_ratio(steer_ref, CAR)  # the four wheels' mean speed
        if self._act_split is not None:  # the front axle's share χ of m·a: χ − ½ of it moved from the rear (a = 0: none)
            ctrl[self._act_split] = (vehicle.front_drive_share(accel, CAR) - (1 - CAR.drive_rear_share)) * accel

    def place(self, x, y, theta, speed, steer):
        """Puts the car at rear-axle pose (x, y, θ), rolling at `speed` with wheels at the
        Ackermann angles of `steer`, its yaw rate the bicycle's s·tan φ / L."""
        self._qpos[0:3] = (x, y, self._ride_height)
        self._qpos[3:7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        self._qvel[:] = 0.0
        self._qvel[0:2] = (speed * math.cos(theta), speed * math.sin(theta))
        yaw_rate = speed * math.tan(steer) / CAR.wheelbase
        self._qvel[5] = yaw_rate
        dl, dr = vehicle.ackermann_angles(steer, CAR)
        self._qpos[self._steer_qpos[0]], self._qpos[self._steer_qpos[1]] = dl, dr
        # each wheel rolls at its own speed about the turning centre
        for dof, (wx, wy), delta in zip(self._spin_qvel, CAR.wheel_positions().values(), (0, 0, dl, dr)):
            vx, vy = speed - yaw_rate * wy, yaw_rate * wx
            self._qvel[dof] = (vx * math.cos(delta) + vy * math.sin(delta)) / CAR.wheel_radius
        self.command(steer, 0.0, speed)
        if self.tyre is not None:
            self.tyre.reset()


def car_xml(track: Track, tyre: str = "slip", paint: bool = True) -> str:
    """The car's MJCF seen on `track` (`pgmj.rendering.track_view.track_scene`), with the track's paint in it (two
    visual-only meshes) unless `paint` is False (the race's train tracks, a different one each episode)."""
    from pgmj.rendering import track_view

    xml = model_path(vehicle.model_filename(tyre)).read_text()
    if paint:
        assets, geoms = track_meshes(track)
        xml = xml.replace("  </asset>", assets + "\n  </asset>", 1)
        xml = xml.replace('    <body name="chassis"', geoms + '\n    <body name="chassis"', 1)
    return track_view.track_scene(xml, track.points, float(track.widths.max()), CAR.wheelbase / 2)


def _physics(track: Track = None, tyre: str = "slip", paint: bool = True) -> Physics:
    if track is None:
        return Physics.from_xml_path(str(model_path(vehicle.model_filename(tyre))))
    return Physics.from_xml_string(car_xml(track, tyre, paint))


class _Car(pgmj_base.Task):
    """What the car tasks share: the bicycle inputs (a, φ) applied as the module doc says."""

    control_timestep = DRIVE_CONTROL_TIMESTEP

    @property
    def speed_reference(self) -> float:
        """s_ref (m/s): the integral of the applied accelerations, the rear speed servo's target."""
        return self._speed_ref

    def _reset_references(self, speed, steer):
        self._speed_ref, self._steer_ref = float(speed), float(steer)

    def _apply(self, physics, accel, steer):
        self._steer_ref, accel, speed, self._speed_ref = servo_references(self._speed_ref, self._steer_ref, accel,
                                                                          steer, self.control_timestep, physics.speed())
        physics.command(self._steer_ref, accel, speed)


class Drive(_Car):
    """Drive by the kinematic bicycle's inputs; for scripted manoeuvres and validation.

    | Observation | shape | unit         | meaning                                          |
    |-------------|-------|--------------|--------------------------------------------------|
    | ``pose``    | (3,)  | m, m, rad    | rear-axle centre (x, y) and heading θ            |
    | ``speed``   | (1,)  | m/s          | s, the rear axle's velocity along the heading    |
    | ``steer``   | (1,)  | rad          | φ recovered from the actual front-wheel angles  |

    | Action | shape | bounds                                  | meaning                                    |
    |--------|-------|-----------------------------------------|--------------------------------------------|
    | (a, φ) | (2,)  | [−9.51, 9.51] m/s², [−0.4189, 0.4189] rad | bicycle acceleration and steering angle (left +) |

    | Reward      | 0 every step (no objective)                                   |
    | Start       | rear axle at ``initial_pose`` (x, y, θ), at ``initial_speed`` with ``initial_steer``; default all 0 |
    | Termination | none (a physics blow-up ends the episode with discount 0)     |
    | Truncation  | at ``time_limit`` (default 20 s); control at 100 Hz (``control_timestep``) |
    """

    def __init__(self, initial_pose=(0.0, 0.0, 0.0), initial_speed=0.0, initial_steer=0.0,
                 control_timestep=DRIVE_CONTROL_TIMESTEP, random=None):
        if not (isinstance(control_timestep, (int, float)) and math.isfinite(control_timestep) and control_timestep > 0):
            raise ValueError(f"control_timestep must be a positive multiple of the model's physics step "
                             f"({CAR.timestep} s in the committed models), got {control_timestep!r}")
        self.control_timestep = float(control_timestep)
        pose = np.asarray(initial_pose, dtype=np.float64)
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise ValueError(f"initial_pose must be three finite numbers (x, y, θ), got {initial_pose!r}")
        if not CAR.speed_min <= initial_speed <= CAR.speed_cap:
            raise ValueError(f"initial_speed must be in [{CAR.speed_min}, {CAR.speed_cap}] m/s, got {initial_speed!r}")
        if not abs(initial_steer) <= CAR.steer_max:
            raise ValueError(f"initial_steer must be within ±{CAR.steer_max} rad, got {initial_steer!r}")
        self._initial = (*pose.tolist(), float(initial_speed), float(initial_steer))
        self._action_spec = specs.BoundedArray((2,), np.float64, [-CAR.accel_max, -CAR.steer_max],
                                               [CAR.accel_max, CAR.steer_max], name="accel_steer")
        self._observation_spec = {"pose": specs.Array((3,), np.float64, name="pose"),
                                  "speed": specs.Array((1,), np.float64, name="speed"),
                                  "steer": specs.Array((1,), np.float64, name="steer")}
        super().__init__(random=random)

    def initialize_episode(self, physics):
        physics.place(*self._initial)
        self._reset_references(self._initial[3], self._initial[4])
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        accel, steer = self.checked_action(action)
        self._apply(physics, accel, steer)

    def get_observation(self, physics):
        pose = physics.rear_axle_pose()
        return {"pose": pose, "speed": np.array((physics.speed(),)), "steer": np.array((physics.steer_angle(),))}

    def get_reward(self, physics):
        return 0.0


class Lane(_Car):
    """Keep the lane at constant speed: the car's analogue of cart-pole balance.

    | Observation ``state`` | index | unit  | meaning                                                   |
    |-----------------------|-------|-------|-----------------------------------------------------------|
    | e_y                   | 0     | m     | rear-axle offset from the centreline, left positive      |
    | ė_y                   | 1     | m/s   | its rate (rear-axle velocity along the lane normal)      |
    | e_ψ                   | 2     | rad   | heading minus the centreline's heading, in (−π, π]       |
    | ė_ψ                   | 3     | rad/s | yaw rate minus curvature × speed along the centreline    |

    | Action (``lane``)            | DiscreteArray(2): 0 steers full left (φ = +0.4189 rad), 1 full right (`LANE_STEER_BY_ACTION`) |
    | Action (``lane_continuous``) | BoundedArray (1,): φ in [−0.4189, 0.4189] rad, left positive |

    | Reward      | +1 every step, the terminating step included                                   |
    | Start       | on the centreline at arc length ``start_arc``, e_y and e_ψ each U(−0.05, 0.05) (m, rad), at ``speed``, steered to the lane's curvature |
    | Termination | discount 0 when abs(e_y) > ``lane_half_width`` (0.4 m) or abs(e_ψ) > ``heading_limit`` (0.5 rad) |
    | Truncation  | discount 1 after 500 steps at 50 Hz (10 s)                                     |

    The speed (default 2 m/s) is held by the drive servo (a = 0). Geometry:
    ``track_radius`` and ``track_pinch`` shape the default loop
    (`peanut_centreline`), or ``centreline`` gives any closed (N, 2) polyline.
    """

    control_timestep = LANE_CONTROL_TIMESTEP

    def __init__(self, continuous=False, speed=2.0, lane_half_width=0.4, heading_limit=LANE_HEADING_LIMIT,
                 track_radius=4.0, track_pinch=0.35, centreline=None, start_arc=0.0,
                 start_range=0.05, random=None):
        if not (math.isfinite(speed) and 0 < speed <= CAR.speed_cap):
            raise ValueError(f"speed must be in (0, {CAR.speed_cap}] m/s, got {speed!r}")
        if not (math.isfinite(heading_limit) and 0 < heading_limit <= math.pi):
            raise ValueError(f"heading_limit must be in (0, π] rad, got {heading_limit!r}")
        if centreline is None:
            centreline = peanut_centreline(track_radius, track_pinch)
        self.track = Track(centreline, lane_half_width)
        self.speed = float(speed)
        self.heading_limit = float(heading_limit)
        self.start_arc = float(start_arc)
        self.start_range = float(start_range)
        self._continuous = continuous
        if continuous:
            self._action_spec = specs.BoundedArray((1,), np.float64, -CAR.steer_max, CAR.steer_max, name="steer")
        else:
            self._action_spec = specs.DiscreteArray(2, name="steer_left_right")
        self._observation_spec = {"state": specs.Array((4,), np.float64, name="state")}
        self._state = np.zeros(4)
        self._nearest = None
        super().__init__(random=random)

    @property
    def continuous(self) -> bool:
        """True: the action is a BoundedArray (Gaussian policies); False: a DiscreteArray."""
        return self._continuous

    def initialize_episode(self, physics):
        x, y, heading, kappa = self.track.pose_at(self.start_arc)
        e_y, e_psi = self.random.uniform(-self.start_range, self.start_range, size=2)
        steer = float(np.clip(math.atan(CAR.wheelbase * kappa), -CAR.steer_max, CAR.steer_max))
        physics.place(x - e_y * math.sin(heading), y + e_y * math.cos(heading), heading + e_psi,
                      self.speed, steer)
        self._reset_references(self.speed, steer)
        self._nearest = None  # the centreline sample nearest the car, searched near its last value
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        if self._continuous:
            steer = self.checked_action(action)[0]
        else:
            steer = LANE_STEER_BY_ACTION[self.checked_action(action)]
        self._apply(physics, 0.0, steer)

    def lane_state(self, physics):
        """(e_y, ė_y, e_ψ, ė_ψ) of the car now; remembers the nearest centreline sample for the next call."""
        state, self._nearest = self.lane_state_at(physics.planar_state(), self._nearest)
        return state

    def lane_state_at(self, planar_state, nearest):
        """((e_y, ė_y, e_ψ, ė_ψ), the nearest centreline sample) of the planar state (x, y, θ, ẋ, ẏ, θ̇), searching
        near `nearest` (the last step's sample, or None)."""
        x, y, theta, vx, vy, yaw_rate = planar_state
        nearest = self.track.nearest((x, y), nearest)
        state, _, _ = self.track.frenet((x, y), (vx, vy), yaw_rate, theta, nearest=nearest)
        return state, nearest

    def get_observation(self, physics):
        self._state = self.lane_state(physics)
        return {"state": self._state}

    def get_reward(self, physics):
        return 1.0

    def get_termination(self, physics):
        e_y, _, e_psi, _ = self._state  # get_observation ran just before, on this physics state
        return 0.0 if off_lane(e_y, e_psi, self.track.half_width, self.heading_limit) else None

    batched = True

    def episode_variables(self):
        return [self._speed_ref, self._steer_ref, self._nearest]

    def batch_controls(self, actions, ctrl, variables, physics):
        actions = pgmj_base.check_actions(actions, self._action_spec, len(ctrl))
        steers = actions[:, 0].tolist() if self._continuous else [LANE_STEER_BY_ACTION[a] for a in actions.tolist()]
        left, right, motor, servo = physics.actuators()
        for row, variable, steer in zip(ctrl, variables, steers):  # each env's row by the single env's rules
            steer_ref, accel, speed, variable[0] = servo_references(variable[0], variable[1], 0.0, steer,
                                                                    self.control_timestep)
            variable[1] = steer_ref
            row[left], row[right] = vehicle.ackermann_angles(steer_ref, CAR)
            row[motor], row[servo] = accel, speed * vehicle.drive_shaft_ratio(steer_ref, CAR)  # as `Physics.command`

    def batch_outcome(self, qpos, qvel, ctrl, variables):
        states = np.empty((len(qpos), 4))
        for i, (q, v, variable) in enumerate(zip(qpos.tolist(), qvel.tolist(), variables)):
            states[i], variable[2] = self.lane_state_at(planar_state_of(q, v), variable[2])
        return states, np.ones(len(qpos)), off_lane(states[:, 0], states[:, 2], self.track.half_width,
                                                    self.heading_limit)


CarTask = _Car  # public: the race task (pgmj.tasks.race) drives by the same inputs
car_physics = _physics  # public: the car's Physics with a track painted in


def _environment(physics, task, time_limit, environment_kwargs):
    return pgmj_base.Environment(physics, task, time_limit=time_limit, control_timestep=task.control_timestep,
                                 **(environment_kwargs or {}))


@SUITE.add("validation")
def drive(time_limit=DRIVE_TIME_LIMIT, random=None, environment_kwargs=None, tyre=DEFAULT_TYRE, **task_kwargs):
    """Drive by (a, φ); observations pose, speed, steer; no termination."""
    return _environment(_physics(None, tyre), Drive(random=random, **task_kwargs), time_limit, environment_kwargs)


@SUITE.add("analogy")
def lane(time_limit=LANE_STEPS * LANE_CONTROL_TIMESTEP, random=None, environment_kwargs=None, tyre=DEFAULT_TYRE,
         **task_kwargs):
    """Keep the lane at 2 m/s with full-left / full-right steering; 500 steps at 50 Hz."""
    vehicle.model_filename(tyre)  # an unknown tyre fails before the task is built
    task = Lane(random=random, **task_kwargs)
    return _environment(_physics(task.track, tyre), task, time_limit, environment_kwargs)


@SUITE.add("analogy")
def lane_continuous(time_limit=LANE_STEPS * LANE_CONTROL_TIMESTEP, random=None, environment_kwargs=None,
                    tyre=DEFAULT_TYRE, **task_kwargs):
    """`lane` with a continuous steering angle φ in [−0.4189, 0.4189] rad."""
    vehicle.model_filename(tyre)
    task = Lane(continuous=True, random=random, **task_kwargs)
    return _environment(_physics(task.track, tyre), task, time_limit, environment_kwargs)
