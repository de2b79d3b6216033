"""CommonRoad's single-track drift model (STD) with the F1TENTH's parameters: a reference with wheel dynamics.

`vehiclemodels.vehicle_dynamics_std` (``commonroad-vehicle-models`` 3.0.2; Althoff and Würsching, "CommonRoad:
Vehicle Models", 2020) is the single track with a spin state per axle (ω_f, ω_r), Pacejka's Magic Formula for pure
and combined slip (longitudinal slip κ = 1 − R·ω/u_w), and load transfer from the commanded acceleration. Its
state (x, y, δ, v, ψ, ψ̇, β, ω_f, ω_r): the CoG's position, the front wheels' angle, the CoG's speed, the heading,
the yaw rate, the CoG's sideslip and the axles' spin rates.

`parameters` writes the F1TENTH once into CommonRoad's parameter set (docs/REFERENCE.md, "CommonRoad's
single-track drift model (STD)"):

- l_f, l_r, m, I_z, h (as h_s), R_w from `pgmj.reference.vehicle.F1TENTH`; each axle's spin inertia I_y_w that
  of its two wheels, 2·½·m_w·R²;
- lateral tyre: D_y = p_dy1·F_z with p_dy1 = μ, and K_y = p_ky1·F_z (STD's own simplification, one p_ky1 for both
  axles) with p_ky1 = −μ·C_Sr: the rear axle's cornering stiffness is F1TENTH's exactly; the front's is
  C_Sr/C_Sf − 1 = 15.6 % too stiff, so STD's understeer gradient is 0.0037 rad/g where the single track's is 0.0316
  (that cannot match: the F1TENTH's understeer comes wholly from C_Sf ≠ C_Sr). The shape p_cy1 = 1.3507 and
  curvature p_ey1 are CommonRoad's (the ADAMS handbook's full-size tyre; no F1TENTH source gives them): with the
  F1TENTH's low stiffness (B_y = C_Sr/p_cy1 = 4.04) the force peaks at α = tan(π/(2·p_cy1))/B_y = 33.5°, where
  the linear law saturates at 1/C_S = 10.5°; at 10.5° it gives 0.76·μ·F_z;
- longitudinal tyre: p_dx1 = μ (the friction circle round at μ, as the car's); p_kx1, p_cx1, p_ex1 CommonRoad's
  full-size set (no F1TENTH source gives them);
- combined slip: CommonRoad's coefficients with their slip-angle axis stretched as the lateral curve's is, by
  (−p_ky1/p_dy1 of CommonRoad's tyre = 20.9 /rad) / C_Sr = 3.83 (r_bx1, r_by2, r_vy4 divided by it, the shifts
  r_by3, r_hx1 multiplied): a wheel at a given fraction of its lateral curve keeps the same share of its
  longitudinal force. Unstretched, 5° of slip angle (a third of the F1TENTH's lateral curve) halved the
  longitudinal force (G_xα = cos(r_cx1·atan(r_bx1·α)) = 0.47), and braking at a_max in a 0.52·μ·g turn reached
  6.6 m/s²;
- the drive: STD's engine and brake torques m·R_w·u (u its acceleration input) split front/rear by T_se and T_sb;
  `simulate_step` sets both (in the parameter object it is given) to the car's torque-sensing centre
  differential, `vehicle.front_drive_share` of the commanded acceleration (73/27 braking at a_max, 31/69 at full
  throttle). STD has no speed servo (its drive is open loop: at u = 0 it slows from 3.0 to 2.91 m/s in 3 s on a
  φ = 0.05 circle); `derivative` puts the car's in front of it: u = (m_eff·a_motor + k_v·(s_ref − R·(ω_f + ω_r)/2))/m, the motor's feed-forward and the VESC's speed loop
  on the wheels' mean rim speed (`pgmj.tasks.f1tenth`'s drive; its reference s_ref comes from the caller, the
  car's `servo_references`), within the current limit.

STD's spin states make it stiff (a rolling wheel's slip relaxes at R²·K_x/(I_y_w·v) ≈ 1700 1/s at 3 m/s), so
`simulate_step` integrates one control step with scipy's LSODA (`scipy.integrate.odeint`, as CommonRoad's own
examples do), the inputs held over the step.
"""

import math

import numpy as np
from scipy.integrate import odeint
from vehiclemodels.vehicle_dynamics_std import vehicle_dynamics_std
from vehiclemodels.vehicle_parameters import setup_vehicle_parameters

from pgmj.reference.vehicle import F1TENTH, VehicleParameters, front_drive_share

COMMONROAD_VEHICLE = 1  # the parameter file whose tyre set (parameters_tire.yaml, shared by all four) is kept


def parameters(p: VehicleParameters = F1TENTH):
    """CommonRoad's parameter object (a `vehiclemodels.vehicle_parameters.VehicleParameters`) for the car `p`
    (the module doc lists what comes from where)."""
    q = setup_vehicle_parameters(COMMONROAD_VEHICLE)
    q.a, q.b, q.m, q.I_z, q.h_s, q.h_cg = p.lf, p.lr, p.mass, p.yaw_inertia, p.h, p.h
    q.R_w = p.wheel_radius
    q.I_y_w = 2 * p.wheel_spin_inertia
    q.l, q.w = p.body_length, p.body_width
    q.T_sb, q.T_se = front_drive_share(-p.accel_max, p), front_drive_share(p.accel_max, p)
    q.steering.min, q.steering.max = -p.steer_max, p.steer_max
    q.steering.v_min, q.steering.v_max = -p.steer_rate_max, p.steer_rate_max
    q.longitudinal.v_min, q.longitudinal.v_max = p.speed_min, p.speed_max
    q.longitudinal.v_switch, q.longitudinal.a_max = p.v_switch, p.accel_max
    stretch = (-q.tire.p_ky1 / q.tire.p_dy1) / p.C_Sr  # CommonRoad's tyre's slip angles / the F1TENTH's: 3.83
    q.tire.p_dy1 = p.mu
    q.tire.p_ky1 = -p.mu * p.C_Sr
    q.tire.p_dx1 = p.mu
    # combined slip: the same reduction at the same fraction of the pure-slip curve, its α axis stretched
    q.tire.r_bx1, q.tire.r_by2, q.tire.r_vy4 = (q.tire.r_bx1 / stretch, q.tire.r_by2 / stretch,
                                                q.tire.r_vy4 / stretch)
    q.tire.r_by3, q.tire.r_hx1 = q.tire.r_by3 * stretch, q.tire.r_hx1 * stretch
    return q


def cornering_stiffness(q, p: VehicleParameters = F1TENTH) -> tuple[float, float]:
    """STD's (C_αf, C_αr) at the static loads, N/rad: −p_ky1·F_z (the slope of its Magic Formula at α = 0)."""
    front, rear = p.axle_loads()
    return -q.tire.p_ky1 * front, -q.tire.p_ky1 * rear


def from_single_track(state, p: VehicleParameters = F1TENTH, steer: float = 0.0) -> np.ndarray:
    """STD's state for a `pgmj.reference.single_track` state (x, y, ψ, v_x, v_y, r, s_ref), the wheels rolling."""
    x, y, psi, vx, vy, r = (float(v) for v in np.asarray(state)[:6])
    speed, beta = math.hypot(vx, vy), math.atan2(vy, vx)
    front = (vx * math.cos(steer) + (vy + p.lf * r) * math.sin(steer)) / p.wheel_radius
    return np.array((x, y, steer, speed, psi, r, beta, front, vx / p.wheel_radius))


def body_velocity(state) -> tuple[float, float]:
    """(v_x, v_y) of the CoG in the body frame."""
    return state[3] * math.cos(state[6]), state[3] * math.sin(state[6])


def rear_sideslip(state, p: VehicleParameters = F1TENTH) -> float:
    """β_r: the angle from the heading to the rear axle's velocity (rad), as `single_track.rear_sideslip`'s."""
    vx, vy = body_velocity(state)
    return math.atan2(vy - p.lr * state[5], vx)


def wheel_speed(state, p: VehicleParameters = F1TENTH) -> float:
    """The axles' mean rim speed R·(ω_f + ω_r)/2 (m/s): what the car's speed servo reads."""
    return p.wheel_radius * 0.5 * (state[7] + state[8])


def drive_input(state, motor: float, speed_ref: float, p: VehicleParameters = F1TENTH) -> float:
    """STD's acceleration input u for the car's drive: (m_eff·a_motor + k_v·(s_ref − wheel speed))/m, the tyre
    force within the motor's current limit, over m (STD's torques are m·R_w·u)."""
    force = p.effective_mass * motor + p.motor_kv * (speed_ref - wheel_speed(state, p))
    return float(np.clip(force, -p.drive_force_limit, p.drive_force_limit)) / p.mass


def derivative(state, steer: float, motor: float, speed_ref: float, q, p: VehicleParameters = F1TENTH) -> list:
    """d/dt of STD's state with the front wheels held at `steer` (its steering-rate input 0) and the car's drive."""
    x = [float(v) for v in state]
    x[2] = steer
    u = drive_input(x, motor, speed_ref, p)
    return vehicle_dynamics_std(x, [0.0, u], q)


def simulate_step(state, steer: float, motor: float, speed_ref: float, dt: float, q,
                  p: VehicleParameters = F1TENTH) -> np.ndarray:
    """STD's state after `dt` s with the inputs held (LSODA). Raises FloatingPointError if it leaves the finite."""
    split = front_drive_share(motor, p)
    q.T_sb = q.T_se = split  # the car's centre differential at this command (`vehicle.front_drive_share`)
    start = np.array(state, float)
    start[2] = steer
    end = odeint(lambda s, t: derivative(s, steer, motor, speed_ref, q, p), start, (0.0, dt),
                 rtol=1e-7, atol=1e-9, mxstep=20000)[-1]
    end[2] = steer
    end[7:9] = np.maximum(end[7:9], 0.0)  # STD forbids negative wheel spin (its own clamp)
    if not np.all(np.isfinite(end)):
        raise FloatingPointError(f"STD left the finite: {end}")
    return end

