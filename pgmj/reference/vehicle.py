"""The F1TENTH car as one parameter table, and the MJCF generated from it.

Every number of the car lives in `VehicleParameters`. `F1TENTH` holds
f1tenth_gym's defaults (docs/REFERENCE.md); the fields marked *chosen*
are not in the reference and are modelling choices of pgmj. A different car is
a different table:

    write_mjcf(dataclasses.replace(F1TENTH, mass=5.0), "models/my_car.xml")

``python -m pgmj.reference.vehicle`` regenerates ``models/f1tenth.xml``; a test checks
that the committed file is up to date.

Model structure (all angles in radians, ``<compiler angle="radian"/>``):

- ``chassis``: a free body whose frame is the rear-axle centre at wheel-centre
  height, x forward, y left. Its inertial gives the total mass, CoG (lr ahead
  of the rear axle, h above the ground) and yaw inertia once the wheels are
  added. Site ``rear_axle`` is the bicycle model's reference point.
- Four wheels on spin hinges; the front two also on steering hinges (kingpin
  through the wheel centre, so a point contact exerts no scrub torque). The
  collision geom is a sphere of the wheel radius plus half its static deflection
  (so that it rolls at the wheel radius; one contact point straight
  under the hub); a cylinder is drawn. Wheels collide with the floor only.
- Steering: two position servos, one per front wheel, whose targets are the
  Ackermann angles of the bicycle angle φ (`ackermann_angles`).
- Drive (issue 29): one motor under speed control with a current limit, driving the four wheels through a
  centre and two axle differentials, modelled by fixed tendons. ``drive_shaft`` (¼ of each wheel's spin: the
  motor's shaft through open differentials, so equal torques and free wheel speeds) carries the motor:
  ``drive_accel``, the feed-forward m_eff·a (control: the bicycle's a in m/s²), and ``drive_speed``, the speed
  servo (control: the shaft's reference speed, s_ref·`drive_shaft_ratio`(φ), m/s at the rim; gain
  ``motor_kv``); the tendon's ``actuatorfrcrange`` is the current limit (``drive_force_limit`` N at the
  tyres). ``centre_differential`` (½ of each front wheel less ½ of each rear one) carries ``drive_split``: the
  centre differential's torque split, which moves χ − ½ of the feed-forward to the front, χ =
  `front_drive_share`(a) = (l_r − a·h/g)/L (a torque-sensing differential at its bias: each axle's share of
  the load). So the split is 52/48 at a = 0, 73/27 braking at a_max and 31/69 at full throttle, and nothing
  circulates between the axles in a steady turn. Front wheels cannot spin up: the servo reads the
  four wheels' mean and its reference stays within ``speed_lead`` of the car
  (`pgmj.tasks.f1tenth.servo_references`). The motor at zero current (the drive's actuators off) coasts.
- Tyres, two models (`TYRES`; ``mjcf(p, tyre)``, ``models/f1tenth.xml`` is
  "rigid", ``models/f1tenth_slip.xml`` is "slip"):
  - "rigid": Coulomb friction μ at one point contact (condim 3, elliptic cone).
    The contact's force grows from zero with its depth (`contact_solimp`); its
    friction is soft in MuJoCo's main solve (impratio 0.01, so that a sliding
    contact's friction does not inflate its normal force and kick the car up) and
    made hard again by the no-slip pass (`noslip_iterations`): a tyre rolls
    without creep until its friction cone saturates, then slides. No cornering
    stiffness: this car follows the kinematic bicycle up to the friction limit.
  - "slip": the same contact, and each wheel also on a compliant vertical
    hinge ``slip_<wheel>`` whose axis is ``tyre_trail`` t ahead of the
    contact, with a spring that follows the wheel's own load,
    k = μ·C_S·t·(F_z − m_w·g) (`slip_hinge_stiffness_per_newton`; set once a
    control step by `pgmj.tasks.tyre` from the wheel's touch sensor; the
    generator writes its static value). The contact rolls without slip along the
    wheel, so a lateral force F turns the wheel by α = F/C_α, C_α = μ·C_S·F_z, away
    from the knuckle: the knuckle (and the chassis) slip by α, f1tenth_gym's
    linear ST tyre per wheel. It saturates where the contact does, at μ·F_z, and
    shares the friction ellipse with the drive force there (the hinge stops at
    ±``tyre_slip_range``, about 1/C_S). The wheel turned into its velocity would take no drag: a tyre's force
    is square to its knuckle, so `pgmj.tasks.tyre` adds a torque R·F_y·sin α against the wheel's spin
    (F_y = min(μ·C_S·F̄_z·|α|, μ·F̄_z); the numerics carry t, μ and R), which the contact carries inside its
    friction ellipse: a slide costs energy (issue 29). The hinge is a caster: its angle relaxes
    over a length t (6 ms at 2 m/s), stepped explicitly, so stably only while
    s·dt/t < 2: below 10 m/s at dt = 2.5 ms and t = 12.5 mm. In reverse a caster leads and
    is unstable (it ran past its ±0.2 rad stops, the yaw rate 89 % above kinematic at −1 m/s), so while the car
    reverses `pgmj.tasks.tyre` moves the hinges' axes t behind the contacts, where they trail again. Longitudinal slip stays rigid. The car's top speed is
    ``speed_cap`` (12 m/s), where the caster stays stable braking at a_max.
- No suspension: a rigid chassis on four contacts whose compliance (0.6–0.75 mm
  of static depth) is the only roll stiffness; both axles take about half the
  lateral load transfer. On flat ground the car stays upright (issue 21).
"""

import dataclasses
import math
import pathlib
import sys

import numpy as np


@dataclasses.dataclass(frozen=True)
class VehicleParameters:
    # f1tenth_gym defaults (docs/REFERENCE.md, "F1TENTH vehicle parameters")
    mu: float = 1.0489                 # tyre-road friction
    C_Sf: float = 4.718                # normalised cornering stiffness, front (1/rad); ST model only
    C_Sr: float = 5.4562               # normalised cornering stiffness, rear (1/rad); ST model only
    lf: float = 0.15875                # CoG to front axle (m)
    lr: float = 0.17145                # CoG to rear axle (m)
    h: float = 0.074                   # CoG height (m)
    mass: float = 3.74                 # total mass (kg)
    yaw_inertia: float = 0.04712       # total yaw inertia about the CoG (kg m²)
    steer_max: float = 0.4189          # bicycle steering limit |φ| (rad)
    steer_rate_max: float = 3.2        # steering rate limit (rad/s)
    v_switch: float = 7.319            # ST model's power-limit speed (m/s); ST model only
    accel_max: float = 9.51            # |a| limit (m/s²)
    speed_min: float = -5.0            # m/s
    speed_max: float = 20.0            # m/s
    body_width: float = 0.31           # m
    body_length: float = 0.58          # m
    wheel_radius: float = 0.05         # m (REFERENCE: "about 0.05 m")
    # chosen (not in docs/REFERENCE.md)
    track_width: float = 0.27          # wheel-centre to wheel-centre (m): body width less one wheel width
    wheel_width: float = 0.04          # m
    wheel_mass: float = 0.08           # kg per wheel, part of `mass`
    body_height: float = 0.04          # drawn box height (m)
    roll_inertia: float = 0.012        # chassis, about x through the CoG (kg m²)
    pitch_inertia: float = 0.04        # chassis, about y through the CoG (kg m²)
    steer_kp: float = 80.0             # steering servo stiffness (N m / rad)
    steer_kv: float = 0.4              # steering servo damping (N m s / rad), about critical: 2·√(kp·I)
    steer_armature: float = 5e-4       # steering hinge reflected inertia (kg m²): √(kp/I) = 400 rad/s, 0.8 rad a
                                       # 2 ms step (1e-4 kg m²: 1.8 rad, and the slip car blew up braking at 8 m/s²)
    speed_kv: float = 200.0            # speed servo gain (N per m/s of speed error) of the single track's rear-axle
                                       # drive (`pgmj.reference.single_track`)
    motor_kv: float = 200.0            # the MuJoCo car's motor speed loop (VESC), N at the tyres per m/s of the drive
                                       # shaft's speed error. The centre coupling dissipates b·Δω² in a turn, which a
                                       # P loop pays with a speed error: at 200 the rigid car ran 0.28 % slow at full
                                       # lock; at 600, 0.11 %. Higher fights the braking (a locking rear slows the
                                       # shaft and the loop pushes): 1000 cut it to 8.9 m/s²
    speed_cap: float = 12.0            # m/s: the MuJoCo car's top speed, below f1tenth_gym's 20: the slip tyre's hinge
                                       # is a caster stepped explicitly (stable while s·dt/t < 2 undamped). At 18 m/s it
                                       # holds a 0.77° limit cycle; braking at a_max in a straight line turns it by
                                       # 11.8° from 16 m/s, 0.88° from 14, 0.06° from 12. The speed reference stops here
    drive_force_limit: float = 40.0    # N at the tyres: the motor's current limit (VESC), m_eff·μ·g rounded up: the
                                       # feed-forward m_eff·a plus the speed servo's correction never exceeds it
    speed_lead: float = 0.15           # m/s: the speed reference never runs further ahead of (or behind) the car
                                       # than this (`pgmj.tasks.f1tenth.servo_references`): no wind-up. With the
                                       # servo on the four wheels' mean it bounds a spinning axle's rim speed to
                                       # s + 2·lead + (the servo's own error)
    drive_rear_share: float = 0.5      # the drive shaft's split to the rear axle (the servo reads the wheels' speeds with
                                       # these weights and drives them so); the feed-forward's split is then moved to
                                       # `front_drive_share` by ``drive_split``. On the skid pad at 0.5 the slip car's
                                       # front lets go first, where the single track (its servo on the rear) breaks
                                       # away at the rear; at 0.9 or 1.0 the car's rear breaks away at 3.01 m/s (single
                                       # track 2.94), but braking at a = 8 m/s² then reaches only 6.1–7.3 m/s² (the front,
                                       # given its load share before the load has moved, locks and nothing reads it)
    centre_diff_damping: float = 0.0   # N m s/rad: a viscous coupling of the front and rear axles' mean wheel speeds
                                       # (none: the split is torque-sensing, `front_drive_share`). A viscous coupling
                                       # braked as well (0.15: 9.47 m/s²) but circulates torque in every turn (the
                                       # front wheels roll 9.5 % faster at full lock): the rigid car ran 0.28 % slow,
                                       # the slip car's rear no longer broke away on the skid pad
    timestep: float = 0.0025           # s: 8 physics steps per lane control step, 4 per drive step. At 2 ms (10 per
                                       # lane step) the no-slip pass below made the lane 11 % slower than before
                                       # issue 21; at 2.5 ms it is as fast (scripts/bench_car.py). At 1 ms it ran 2x slower
    contact_solref: tuple = (0.005, 2.0)   # time constant 2·timestep (MuJoCo's stable floor); damping ratio 2: the
                                       # wheels' vertical modes damped (with 1 a wheel lost contact in 1.3 % of the
                                       # skid pad's steps before breakaway)
    contact_solimp: tuple = (0.0001, 0.99, 0.001, 0.5, 2.0)  # impedance from ~0 at first touch (MuJoCo's floor
                                       # 1e-4) to 0.99 at 1 mm: the normal force grows from zero with depth. With
                                       # the old 0.95 at zero depth a contact carried 95 % of its load at a depth
                                       # of ~8 µm and vanished for a step whenever its corner rose that much: four
                                       # wheels down in 91 % of the skid pad's steps at 0.5 μg (issue 21)
    impratio: float = 0.01             # friction 100x softer than normal in the main solve: a sliding contact's
                                       # friction reference (−b·v, b = 2/(0.99·0.005) = 404 1/s) then no longer
                                       # inflates its normal force and kicks the car up. Fuzz (seed 1, 5e4 steps,
                                       # reversing at full lock included), steps tilted past 15°: impratio 1 tripped
                                       # the rigid car onto its roof within 3000 steps; 0.1, 1042 (rigid) and 28
                                       # (slip); 0.01, none (largest tilt 0.15° and 0.55°)
    noslip_iterations: int = 2         # MuJoCo's no-slip pass then makes rolling contacts hard again: without it
                                       # impratio 0.1 creeps (KS heading error 1.0°, slip car's rear sideslip 8x
                                       # ST's allowance); 2 iterations do what 4 or 20 do. It costs 20 % of a step
    tyre_deflection: float = 0.00062   # m: the rigid car's wheels' static depth in the floor (measured); the
                                       # collision sphere is R + deflection/2, so that the rolling radius at the
                                       # contact (mid-depth) is R
    slip_tyre_deflection: float = 0.00075  # m: the slip car's (its wheel bodies are lighter: MuJoCo's soft contact
                                       # scales with the effective mass)
    gravity: float = 9.81              # MuJoCo's default, and f1tenth_gym's g (m/s²)
    # the slip tyre (chosen; see `slip_hinge_stiffness`)
    tyre_trail: float = 0.0125         # m: the compliant hinge's axis this far ahead of the contact: its relaxation
                                       # length, a quarter of the wheel radius (real tyres: about 0.4–0.8). Stable
                                       # below s = 2·t/timestep = 10 m/s (module doc). ST has none: it slows the
                                       # slip car's slow yaw mode (−22.1 1/s at 15 mm against ST's −27.5)
    tyre_hinge_damping: float = 0.002  # N m s/rad on the hinge (4 % of the spring's rate at 2 m/s): without it the
                                       # nearly massless wheel flailed past its stops in spins at 5 m/s and the
                                       # slip car lost a wheel in 25 % of a forward fuzz's steps (3 % with it)
    tyre_slip_range: float = 0.2       # rad: the hinge's stop, about where μ·F_z saturates it (1/C_S)
    tyre_min_load: float = 2.0         # N: the load-following spring's floor, k ≥ μ·C_S·t·2 N (a wheel in the air
                                       # keeps a little stiffness rather than a free hinge of ~no inertia)
    tyre_max_load: float = 25.0        # N: and its ceiling (2.7x a wheel's static load; beyond a steady state's
                                       # 1.8x). The spring is explicit in MuJoCo's step, stable while
                                       # √(k/I)·dt < 2; k at 25 N is 1.4 N m/rad, √(k/I)·dt = 0.8. Uncapped, a
                                       # braking slide at 6 m/s loaded a wheel to 40 N in 20 ms and blew up
    tyre_load_lag: float = 0.05        # s: the spring follows the load through a first-order lag (a tyre's load
                                       # response). Without it the spring, set from the last substep's normal
                                       # force, pumped the wheels' 80 Hz vertical oscillation in a slide until
                                       # the car blew up (skid pad at 2.8 m/s); with 0.05 s it stays down

    def contact(self, tyre: str) -> dict:
        """The floor contact of `tyre` ("rigid" or "slip"): solref, solimp, impratio, noslip_iterations (the
        same for both) and the static deflection δ (m)."""
        model_filename(tyre)
        return {"solref": self.contact_solref, "solimp": self.contact_solimp, "impratio": self.impratio,
                "noslip_iterations": self.noslip_iterations,
                "deflection": self.tyre_deflection if tyre == "rigid" else self.slip_tyre_deflection}

    def wheel_centre_height(self, tyre: str = "rigid") -> float:
        """The wheel centres' height at rest: the collision sphere R + δ/2 sunk δ into the floor."""
        return self.wheel_radius - self.contact(tyre)["deflection"] / 2

    def tyre_sphere_radius(self, tyre: str = "rigid") -> float:
        return self.wheel_radius + self.contact(tyre)["deflection"] / 2

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr

    @property
    def wheel_spin_inertia(self) -> float:
        return 0.5 * self.wheel_mass * self.wheel_radius ** 2

    @property
    def effective_mass(self) -> float:
        """Mass seen by the drive: m + Σ I_spin / R² (four wheels)."""
        return self.mass + 4 * self.wheel_spin_inertia / self.wheel_radius ** 2

    def axle_loads(self) -> tuple[float, float]:
        """Static (F_zf, F_zr) in N: m·g·lr/L and m·g·lf/L."""
        w = self.mass * self.gravity / self.wheelbase
        return w * self.lr, w * self.lf

    def cornering_stiffness(self) -> tuple[float, float]:
        """(C_αf, C_αr) per axle in N/rad: C_α = μ·C_S·F_z, f1tenth_gym's ST tyre at static load."""
        f, r = self.axle_loads()
        return self.mu * self.C_Sf * f, self.mu * self.C_Sr * r

    def understeer_gradient(self) -> float:
        """K = 1/(μ·C_Sf) − 1/(μ·C_Sr), rad per g of lateral acceleration."""
        return 1 / (self.mu * self.C_Sf) - 1 / (self.mu * self.C_Sr)

    def slip_hinge_stiffness(self, wheel: str) -> float:
        """k of one wheel's compliant hinge (N m/rad) at static load, `slip_hinge_stiffness_per_newton` times
        half its axle's load less the wheel's weight: a lateral force F at the contact, a trail t behind the
        hinge, turns the wheel by α = F/C_α (C_α half its axle's)."""
        front, rear = self.axle_loads()
        load = 0.5 * (front if wheel.startswith("front") else rear)
        return self.slip_hinge_stiffness_per_newton(wheel) * (load - self.wheel_mass * self.gravity)

    def slip_hinge_stiffness_per_newton(self, wheel: str) -> float:
        """dk/dF_z = μ·C_S·t (m/rad): the hinge spring that follows the wheel's own load F_z,
        k = μ·C_S·t·(F_z − m_w·g), so that the wheel's cornering stiffness is ST's C_α = μ·C_S·F_z
        (`pgmj.tasks.tyre` sets it from the contact's normal force). The contact's lateral force F_y also
        accelerates the wheel's own mass m_w, which sits on the knuckle's side of the spring: the spring
        carries F_y − m_w·a_y = F_y·(1 − m_w·g/F_z) in steady cornering, hence the weight taken off (without
        it each wheel was 9 % stiff)."""
        return self.mu * (self.C_Sf if wheel.startswith("front") else self.C_Sr) * self.tyre_trail

    def wheel_positions(self) -> dict[str, tuple[float, float]]:
        """name -> (x, y) in the chassis frame (rear-axle centre origin)."""
        L, half = self.wheelbase, self.track_width / 2
        return {"rear_left": (0.0, half), "rear_right": (0.0, -half),
                "front_left": (L, half), "front_right": (L, -half)}


F1TENTH = VehicleParameters()


def ackermann_angles(phi: float | np.ndarray, params: VehicleParameters = F1TENTH) -> tuple:
    """(δ_left, δ_right) for the bicycle angle φ (left positive).

    REFERENCE: tan δ_in = L/(ρ − W/2), tan δ_out = L/(ρ + W/2), ρ = L/tan φ;
    with signed ρ this is tan δ_left = tan φ / (1 − k tan φ),
    tan δ_right = tan φ / (1 + k tan φ), k = W / (2L). Works on arrays.
    """
    k = params.track_width / (2 * params.wheelbase)
    if isinstance(phi, float):  # the task's per-step call
        t = math.tan(phi)
        return math.atan(t / (1 - k * t)), math.atan(t / (1 + k * t))
    t = np.tan(phi)
    return np.arctan(t / (1 - k * t)), np.arctan(t / (1 + k * t))


def front_drive_share(accel: float, params: VehicleParameters = F1TENTH) -> float:
    """χ, the front axle's share of the drive (or braking) force at the car's acceleration a (m/s², + forward): its
    share of the load, (l_r − a·h/g)/L (`pgmj.reference.limit`'s load transfer of a rigid body), the split a
    torque-sensing centre differential gives when one axle reaches its grip. At a = 0: l_r/L = 0.519; braking at
    a_max: 0.73; full throttle: 0.31."""
    return (params.lr - accel * params.h / params.gravity) / params.wheelbase


def drive_shaft_ratio(phi: float, params: VehicleParameters = F1TENTH) -> float:
    """The drive shaft's speed (the four wheels' mean rim speed ω·R, what the motor's speed servo reads) over the
    rear axle's speed s when the car rolls without slip at the bicycle angle φ: the rear wheels turn at
    s·(1 ∓ k·tan φ), the front ones at s·√((1 ∓ k·tan φ)² + tan²φ), k = W/(2L); 1 straight ahead, 1.047 at
    full lock. The speed servo's reference is s_ref times this, so that in a turn it holds the car at s_ref."""
    k, t = params.track_width / (2 * params.wheelbase), math.tan(phi)
    w = params.drive_rear_share
    return w + (1 - w) / 2 * (math.sqrt((1 - k * t) ** 2 + t * t) + math.sqrt((1 + k * t) ** 2 + t * t))


def bicycle_angle(delta_left: float | np.ndarray, delta_right: float | np.ndarray,
                  params: VehicleParameters = F1TENTH) -> float | np.ndarray:
    """The bicycle angle φ recovered from the two wheel angles: the mean of
    the φ each wheel implies through the inverse of `ackermann_angles`."""
    k = params.track_width / (2 * params.wheelbase)
    if isinstance(delta_left, float) and isinstance(delta_right, float):  # the task's per-step call
        tl, tr = math.tan(delta_left), math.tan(delta_right)
        return 0.5 * (math.atan(tl / (1 + k * tl)) + math.atan(tr / (1 - k * tr)))
    import numpy as np
    tl, tr = np.tan(delta_left), np.tan(delta_right)
    return 0.5 * (np.arctan(tl / (1 + k * tl)) + np.arctan(tr / (1 - k * tr)))


def max_wheel_angle(params: VehicleParameters = F1TENTH) -> float:
    """The inner wheel's angle at full lock."""
    return float(max(abs(a) for a in ackermann_angles(params.steer_max, params)))


def _f(x) -> str:
    return " ".join(f"{v:.6g}" for v in x) if isinstance(x, (tuple, list)) else f"{x:.6g}"


TYRE_BODY_INERTIA = 1e-6  # kg m², each axis: the slip tyre's wheel body (its spin inertia is the spin joint's armature)


def wheel_body_inertia(p: VehicleParameters, tyre: str = "rigid") -> tuple[tuple, float]:
    """(side, spin, side) diagonal inertia of a wheel body, and its spin joint's armature.

    Rigid: a disc's inertia on the body. Slip: the body that swings on the compliant hinge
    carries the wheel's mass but almost no inertia, and the spin inertia moves to the spin
    joint's armature. A disc's own yaw inertia (6e-5 kg m²) on the hinge spring k = C_α·t
    would lag the steering by ~12 ms (√(k/I) = 83 rad/s), a transient slip angle of the
    wrong sign at every steering step that ST does not have."""
    spin_i = p.wheel_spin_inertia
    if tyre == "slip":
        return (TYRE_BODY_INERTIA,) * 3, spin_i
    side_i = p.wheel_mass * (3 * p.wheel_radius ** 2 + p.wheel_width ** 2) / 12
    return (side_i, spin_i, side_i), 0.0


def chassis_inertial(p: VehicleParameters, tyre: str = "rigid") -> tuple[float, tuple, tuple]:
    """Chassis mass, CoG position and diagonal inertia such that chassis plus wheels
    have the table's total mass, CoG (lr ahead of the rear axle, h above ground)
    and yaw inertia."""
    m_c = p.mass - 4 * p.wheel_mass
    cog = (p.lr, 0.0, p.h - p.wheel_centre_height(tyre))
    # yaw inertia the wheels contribute about the CoG: parallel axis + own
    wheel_own_yaw = wheel_body_inertia(p, tyre)[0][2]
    wheels = sum(p.wheel_mass * ((x - p.lr) ** 2 + y ** 2) + wheel_own_yaw
                 for x, y in p.wheel_positions().values())
    # the chassis CoG sits a little off the total CoG: shift it so the total is right
    cx = (p.mass * p.lr - 4 * p.wheel_mass * (sum(x for x, _ in p.wheel_positions().values()) / 4)) / m_c
    cz = (p.mass * (p.h - p.wheel_centre_height(tyre))) / m_c  # wheels sit at z = 0 (the frame's height)
    izz = p.yaw_inertia - wheels - m_c * (cx - p.lr) ** 2
    if izz <= 0:
        raise ValueError(f"the wheels alone exceed the yaw inertia {p.yaw_inertia} kg m²; lighten them")
    return m_c, (cx, 0.0, cz), (p.roll_inertia, p.pitch_inertia, izz)


TYRES = ("slip", "rigid")


def model_filename(tyre: str) -> str:
    """models/ file of the car with `tyre`: f1tenth.xml (rigid) or f1tenth_slip.xml."""
    if tyre not in TYRES:
        raise ValueError(f"tyre must be one of {', '.join(TYRES)}, got {tyre!r}")
    return "f1tenth.xml" if tyre == "rigid" else "f1tenth_slip.xml"


def mjcf(p: VehicleParameters = F1TENTH, tyre: str = "rigid") -> str:
    """The MJCF text of the car on a floor (tyre "rigid": Coulomb point contacts only; "slip": each
    wheel also on a compliant vertical hinge, see the module doc), with a chase camera and two top-down ones: ``top_down``
    (16 m up, the whole default lane) and ``top_down_close`` (6.2 m up over the test area of the
    video check's figure of eight, x in ±2.5 m and y in ±3.3 m, about 1 cm a pixel at 640×480)."""
    m_c, cog, inertia = chassis_inertial(p, tyre)
    L, R = p.wheelbase, p.wheel_radius
    wheel_inertia, spin_armature = wheel_body_inertia(p, tyre)
    steer_range = max_wheel_angle(p) + 0.05
    floor = p.contact(tyre)
    contact = (f'solref="{_f(floor["solref"])}" solimp="{_f(floor["solimp"])}" '
               f'friction="{_f(p.mu)} 0 0" condim="3"')
    armature = f' armature="{_f(spin_armature)}"' if spin_armature else ""
    wheels = []
    for name, (x, y) in p.wheel_positions().items():
        steer = (f'\n        <joint name="steer_{name}" type="hinge" axis="0 0 1" range="{_f((-steer_range, steer_range))}" '
                 f'armature="{_f(p.steer_armature)}"/>') if name.startswith("front") else ""
        if tyre == "slip":
            steer += (f'\n        <joint name="slip_{name}" type="hinge" axis="0 0 1" pos="{_f(p.tyre_trail)} 0 0" '
                      f'stiffness="{_f(p.slip_hinge_stiffness(name))}" damping="{_f(p.tyre_hinge_damping)}" '
                      f'range="{_f((-p.tyre_slip_range, p.tyre_slip_range))}"/>')
        site = (f'\n        <site name="contact_{name}" type="sphere" size="{_f(1.5 * R)}" group="4" rgba="0 0 0 0"/>'
                if tyre == "slip" else "")
        wheels.append(f"""      <body name="wheel_{name}" pos="{_f((x, y, 0.0))}">{steer}
        <joint name="spin_{name}" type="hinge" axis="0 1 0"{armature}/>
        <inertial pos="0 0 0" mass="{_f(p.wheel_mass)}" diaginertia="{_f(wheel_inertia)}"/>
        <geom name="tyre_{name}" type="sphere" size="{_f(p.tyre_sphere_radius(tyre))}" contype="1" conaffinity="0" {contact} group="3" rgba="0 0 0 0"/>
        <geom name="wheel_{name}" type="cylinder" size="{_f((R, p.wheel_width / 2))}" zaxis="0 1 0" contype="0" conaffinity="0" material="tyre"/>
        <geom name="hub_{name}" type="box" size="{_f((0.6 * R, p.wheel_width / 2 + 0.002, 0.12 * R))}" contype="0" conaffinity="0" material="hub"/>{site}
      </body>""")
    wheels = "\n".join(wheels)
    rear, front = "spin_rear_left spin_rear_right".split(), "spin_front_left spin_front_right".split()
    all_wheels = "\n".join(f'      <joint joint="{j}" coef="{_f(c)}"/>' for j, c in
                           zip(rear + front, (p.drive_rear_share / 2,) * 2 + ((1 - p.drive_rear_share) / 2,) * 2))
    centre = "\n".join(f'      <joint joint="{j}" coef="{c}"/>' for j, c in zip(front + rear, (0.5, 0.5, -0.5, -0.5)))
    steer_servo = "\n".join(
        f'    <position name="steer_{side}" joint="steer_front_{side}" kp="{_f(p.steer_kp)}" kv="{_f(p.steer_kv)}" '
        f'ctrlrange="{_f((-steer_range, steer_range))}"/>' for side in ("left", "right"))
    body_z = p.h - R
    tyre_load = ""
    if tyre == "slip":  # the load-following hinge springs (`slip_hinge_stiffness_per_newton`, `pgmj.tasks.tyre`)
        names = list(p.wheel_positions())
        tyre_data = lambda n: (p.slip_hinge_stiffness_per_newton(n), p.tyre_min_load, p.tyre_max_load, p.tyre_load_lag,
                               p.wheel_mass * p.gravity, p.tyre_trail, p.mu, R)
        tyre_load = ("\n  <sensor>\n" + "\n".join(f'    <touch name="load_{n}" site="contact_{n}"/>' for n in names)
                     + "\n  </sensor>\n  <custom>\n"
                     + "\n".join(f'    <numeric name="slip_stiffness_per_newton_{n}" data="{_f(tyre_data(n))}"/>'
                                  for n in names)
                     + "\n  </custom>")
    return f"""<!-- Generated by pgmj/vehicle.py from its parameter table; edit the table, not this file. -->
<mujoco model="f1tenth">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(p.timestep)}" integrator="implicitfast" cone="elliptic" impratio="{_f(floor["impratio"])}" noslip_iterations="{floor["noslip_iterations"]}"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".32 .33 .35" rgb2=".28 .29 .31" width="512" height="512" mark="edge" markrgb=".4 .4 .42"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
    <material name="body" rgba=".85 .15 .1 1"/>
    <material name="tyre" rgba=".08 .08 .08 1"/>
    <material name="hub" rgba=".7 .7 .7 1"/>
    <material name="track_edge" rgba=".95 .95 .95 1"/>
    <material name="track_centre" rgba=".95 .8 .1 1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 20" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="60 60 0.1" material="grid" contype="1" conaffinity="3" {contact}/>
    <camera name="top_down" pos="0 0 16" xyaxes="1 0 0 0 1 0"/>
    <camera name="top_down_close" pos="0 0 6.2" xyaxes="0 -1 0 1 0 0"/>
    <body name="chassis" pos="0 0 {_f(p.wheel_centre_height(tyre))}">
      <freejoint name="chassis"/>
      <inertial pos="{_f(cog)}" mass="{_f(m_c)}" diaginertia="{_f(inertia)}"/>
      <geom name="body" type="box" pos="{_f((L / 2, 0.0, body_z))}" size="{_f((p.body_length / 2, p.body_width / 2 - p.wheel_width - 0.005, p.body_height / 2))}" contype="2" conaffinity="0" material="body"/>
      <site name="rear_axle" pos="0 0 0" size="0.01" rgba="0 1 0 1"/>
      <camera name="chase" pos="-1.2 0 0.55" xyaxes="0 -1 0 0.4 0 1"/>
{wheels}
    </body>
  </worldbody>
  <tendon>
    <fixed name="drive_shaft" actuatorfrcrange="{_f((-p.drive_force_limit * R, p.drive_force_limit * R))}">
{all_wheels}
    </fixed>
    <fixed name="centre_differential"{f' damping="{_f(p.centre_diff_damping)}"' if p.centre_diff_damping else ""}>
{centre}
    </fixed>
  </tendon>
  <actuator>
{steer_servo}
    <general name="drive_accel" tendon="drive_shaft" gainprm="{_f(p.effective_mass * R)}" ctrlrange="{_f((-p.accel_max, p.accel_max))}"/>
    <general name="drive_split" tendon="centre_differential" gainprm="{_f(p.effective_mass * R)}" ctrlrange="{_f((-p.accel_max, p.accel_max))}"/>
    <general name="drive_speed" tendon="drive_shaft" gainprm="{_f(p.motor_kv * R)}" biastype="affine" biasprm="0 0 {_f(-p.motor_kv * R * R)}" ctrlrange="{_f((p.speed_min, p.speed_max))}"/>
  </actuator>{tyre_load}
</mujoco>
"""


def write_mjcf(params: VehicleParameters = F1TENTH, path: str | pathlib.Path | None = None,
               tyre: str = "rigid") -> pathlib.Path:
    """Writes `mjcf(params, tyre)` to `path` (default: models/`model_filename(tyre)` of this checkout)."""
    path = pathlib.Path(path) if path else (pathlib.Path(__file__).resolve().parent.parent / "models"
                                            / model_filename(tyre))
    path.write_text(mjcf(params, tyre))
    return path


if __name__ == "__main__":
    for tyre in TYRES:
        print(write_mjcf(F1TENTH, tyre=tyre))
