"""The MJCF car is generated from one parameter table, and the table matches docs/REFERENCE.md."""

import dataclasses
import math
import pathlib
import re

import mujoco
import numpy as np
import pytest

from pgmj.reference import vehicle
from pgmj.tasks import model_path

P = vehicle.F1TENTH
REFERENCE_MD = pathlib.Path(__file__).resolve().parents[1] / "docs" / "REFERENCE.md"

# field -> value as REFERENCE.md's "F1TENTH vehicle parameters" and "wheel radius" lines state it
REFERENCE = {"mu": 1.0489, "C_Sf": 4.718, "C_Sr": 5.4562, "lf": 0.15875, "lr": 0.17145, "h": 0.074,
             "mass": 3.74, "yaw_inertia": 0.04712, "steer_max": 0.4189, "steer_rate_max": 3.2,
             "v_switch": 7.319, "accel_max": 9.51, "speed_min": -5.0, "speed_max": 20.0,
             "body_width": 0.31, "body_length": 0.58, "wheel_radius": 0.05}


@pytest.mark.parametrize("field", sorted(REFERENCE))
def test_parameter_table_value_equals_reference(field):
    assert getattr(P, field) == REFERENCE[field], f"{field}: table {getattr(P, field)} vs REFERENCE {REFERENCE[field]}"


def test_reference_md_states_every_reference_value():
    text = REFERENCE_MD.read_text()
    numbers = {float(x) for x in re.findall(r"(?<![\w.])[-−]?\d+\.?\d*", text.replace("−", "-"))}
    missing = [f for f, v in REFERENCE.items() if v not in numbers and -v not in numbers]
    assert not missing, f"values not found in REFERENCE.md: {missing}"
    assert math.isclose(P.wheelbase, 0.3302, abs_tol=1e-12), P.wheelbase


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_committed_xml_is_generated_from_the_table(tyre):
    assert model_path(vehicle.model_filename(tyre)).read_text() == vehicle.mjcf(P, tyre), \
        f"models/{vehicle.model_filename(tyre)} is stale: run python -m pgmj.reference.vehicle"


def test_slip_hinge_springs_follow_the_load_less_the_wheels_weight_from_reference_axle_figures():
    # REFERENCE.md "Tyres with slip": C_αf ≈ 94.3 N/rad, C_αr ≈ 101.0 N/rad per axle at static load
    front, rear = P.cornering_stiffness()
    assert math.isclose(front, 94.3, rel_tol=1e-3) and math.isclose(rear, 101.0, rel_tol=1e-3), (front, rear)
    assert math.isclose(P.understeer_gradient(), 0.0273, rel_tol=2e-3), P.understeer_gradient()
    m = _model(P, "slip")
    weight = P.wheel_mass * P.gravity
    for wheel, axle, c_s in (("front_left", 94.3, P.C_Sf), ("front_right", 94.3, P.C_Sf),
                             ("rear_left", 101.0, P.C_Sr), ("rear_right", 101.0, P.C_Sr)):
        joint = m.joint(f"slip_{wheel}")
        load = 0.5 * axle / (P.mu * c_s)  # the wheel's static F_z from its axle's C_α = μ·C_S·F_z
        # k = μ·C_S·t·(F_z − m_w·g): the spring carries what does not accelerate the wheel's own mass
        assert math.isclose(m.jnt_stiffness[joint.id], P.mu * c_s * P.tyre_trail * (load - weight), rel_tol=1e-3), wheel
        assert math.isclose(m.dof_damping[joint.dofadr[0]], P.tyre_hinge_damping)
        np.testing.assert_allclose(joint.pos, (P.tyre_trail, 0, 0))
        np.testing.assert_allclose(joint.range, (-P.tyre_slip_range, P.tyre_slip_range))
        per_newton, low, high, lag, wheel_weight, trail, mu, radius = m.numeric(f"slip_stiffness_per_newton_{wheel}").data
        assert math.isclose(per_newton, P.mu * c_s * P.tyre_trail, rel_tol=1e-5) and wheel_weight == pytest.approx(weight)
        assert (low, high, lag) == pytest.approx((P.tyre_min_load, P.tyre_max_load, P.tyre_load_lag))
        assert (trail, mu, radius) == pytest.approx((P.tyre_trail, P.mu, P.wheel_radius))  # the slide drag's
        assert m.sensor(f"load_{wheel}").type == mujoco.mjtSensor.mjSENS_TOUCH
    rigid = _model(P)
    assert not any(rigid.joint(j).name.startswith("slip_") for j in range(rigid.njnt))
    assert rigid.nnumeric == 0 and rigid.nsensor == 0


def _model(params=P, tyre="rigid"):
    return mujoco.MjModel.from_xml_string(vehicle.mjcf(params, tyre))


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_compiled_car_has_the_tables_mass_cog_and_yaw_inertia(tyre):
    m = _model(P, tyre)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    chassis = m.body("chassis").id
    total = m.body_subtreemass[chassis]
    com = d.subtree_com[chassis]
    # yaw inertia about the CoG: every body's own inertia plus the parallel-axis term
    izz = 0.0
    for b in range(1, m.nbody):
        r = d.xipos[b] - com
        rot = d.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T
        izz += inertia[2, 2] + m.body_mass[b] * (r[0] ** 2 + r[1] ** 2)
    print(f"mass {total:.5f} kg, CoG x {com[0]:.5f} z {com[2]:.5f} m, I_zz {izz:.6f} kg m²")
    assert math.isclose(total, P.mass, rel_tol=1e-9), total
    assert math.isclose(com[0], P.lr, abs_tol=1e-6), com  # the XML keeps 6 digits
    assert math.isclose(com[2], P.h, abs_tol=1e-6), com
    assert math.isclose(izz, P.yaw_inertia, rel_tol=1e-6), izz


def test_mjcf_lessons_radians_elliptic_condim3_timestep_and_no_wheel_chassis_contact():
    m = _model()
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert 0.001 <= m.opt.timestep <= 0.0025
    for control in (0.01, 0.02):  # drive's and lane's control steps are whole numbers of physics steps
        assert abs(control / m.opt.timestep - round(control / m.opt.timestep)) < 1e-9
    assert P.contact_solref[0] >= 2 * m.opt.timestep  # MuJoCo's stable floor (refsafe)
    assert m.opt.impratio == pytest.approx(P.impratio) and m.opt.noslip_iterations == P.noslip_iterations >= 1
    steer = m.joint("steer_front_left")
    assert math.isclose(steer.range[1], vehicle.max_wheel_angle() + 0.05, rel_tol=1e-6), steer.range  # radians
    assert steer.range[1] < 1.0
    wheel = m.geom("tyre_front_left")
    body = m.geom("body")
    floor = m.geom("floor")
    collide = lambda a, b: bool((a.contype & b.conaffinity) or (b.contype & a.conaffinity))
    assert not collide(wheel, body), "wheels must not collide with the chassis"
    assert not collide(wheel, m.geom("tyre_rear_left")), "wheels must not collide with each other"
    assert collide(wheel, floor) and collide(body, floor)
    assert wheel.condim == 3 and math.isclose(wheel.friction[0], P.mu)
    # the collision sphere is R + δ/2: sunk δ into the floor at rest, it rolls at radius R (mid-depth)
    assert math.isclose(wheel.size[0], P.wheel_radius + P.contact("rigid")["deflection"] / 2, rel_tol=1e-6)


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_the_wheels_static_depth_is_the_tables_tyre_deflection_so_the_rolling_radius_is_R(tyre):
    m = _model(P, tyre)
    d = mujoco.MjData(m)
    for _ in range(1000):  # 2 s at rest
        mujoco.mj_step(m, d)
    depth = P.tyre_sphere_radius(tyre) - d.qpos[2]  # the chassis frame is at the wheel centres' height
    table = P.contact(tyre)["deflection"]
    print(f"{tyre}: static depth {1e3 * depth:.4f} mm (table {1e3 * table} mm), centre {d.qpos[2]:.6f} m")
    assert abs(depth / table - 1) <= 0.02, depth  # measured 0.748 mm (slip), 0.616 mm (rigid)
    assert math.isclose(m.body("chassis").pos[2], P.wheel_centre_height(tyre), rel_tol=1e-6)


def test_a_different_table_gives_a_different_car():
    heavy = dataclasses.replace(P, mass=5.0, lf=0.2)
    m = _model(heavy)
    assert math.isclose(m.body_subtreemass[m.body("chassis").id], 5.0)
    assert math.isclose(m.body("wheel_front_left").pos[0], 0.2 + P.lr)


@pytest.mark.parametrize("phi", np.linspace(-P.steer_max, P.steer_max, 9))
def test_ackermann_inner_wheel_steers_more_and_bicycle_angle_inverts_it(phi):
    left, right = vehicle.ackermann_angles(phi)
    L, W = P.wheelbase, P.track_width
    if abs(phi) > 1e-9:
        rho = L / math.tan(phi)
        assert math.isclose(math.tan(left), L / (rho - W / 2), rel_tol=1e-9)
        assert math.isclose(math.tan(right), L / (rho + W / 2), rel_tol=1e-9)
        inner, outer = (left, right) if phi > 0 else (right, left)
        assert abs(inner) > abs(outer) > 0
    assert math.isclose(vehicle.bicycle_angle(left, right), phi, abs_tol=1e-12)


def test_chase_and_top_down_cameras_exist_and_the_top_down_view_covers_the_default_lane():
    from pgmj.tasks import f1tenth
    m = _model()
    chase, top = m.camera("chase"), m.camera("top_down")
    assert chase.bodyid[0] == m.body("chassis").id, "the chase camera rides on the chassis"
    track = f1tenth.Lane(random=0).track
    half_view = top.pos[2] * math.tan(math.radians(top.fovy[0]) / 2)  # vertical half-extent on the floor
    extent = np.abs(track.points).max(axis=0) + track.half_width
    print(f"top-down view ±{half_view:.2f} m (vertical, more across), lane extent ±{extent} m")
    assert extent[1] < half_view and extent[0] < half_view * 4 / 3, (extent, half_view)
