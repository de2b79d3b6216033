"""The analogy on the slip car: yaw rate and sideslip, beside the single-track and kinematic models."""

import math

import numpy as np
import pytest

from pgmj.reference import bicycle
from pgmj.study import analogy


@pytest.fixture(scope="module")
def modes():
    return analogy.slip_modes(2.0)


def test_slip_car_lane_modes_match_the_linear_single_track_model(modes):
    mujoco_eig = np.sort(modes.eig_mujoco_slip.real)
    st_eig = np.sort(modes.eig_single_track.real)
    print("MuJoCo slip", mujoco_eig, "ST", st_eig, "MuJoCo rigid", np.sort(modes.eig_mujoco_rigid.real))
    assert np.abs(mujoco_eig[2:]).max() < 0.05 and np.abs(st_eig[2:]).max() < 1e-9  # the double integrator
    # measured −23.9 vs −27.5 (slow yaw–sideslip mode: the tyre's 12.5 mm relaxation length, which ST has not,
    # slows it; −24.2 with 10 mm at the 2 ms step before issue 21) and −60.0 vs −55.3 (fast: the relaxation
    # and the steering servo sit beside it)
    assert mujoco_eig[1] == pytest.approx(st_eig[1], rel=0.15)
    assert mujoco_eig[0] == pytest.approx(st_eig[0], rel=0.25)
    # the rigid car has no such modes: its sideslip dies within one 20 ms lane step (the contacts' stiffness, not
    # a tyre; measured −128.6 and −542.4 1/s with the no-slip pass, below −200 before issue 21)
    assert np.sort(modes.eig_mujoco_rigid.real)[1] < -100
    # the discrete maps agree state by state, input aside (the servo reaches φ only during the step);
    # measured worst 0.076, at ė_ψ's response to e_ψ (−0.52 vs ST's −0.44): the relaxation length again
    a4 = analogy.mujoco_lane_linearisation(2.0, "slip")[0]
    np.testing.assert_allclose(a4, modes.a4_single_track, atol=0.1)


def test_heading_differs_from_course_by_the_single_track_sideslip_on_the_lane():
    rows = analogy.heading_course(2.0)
    for h in rows:
        print(f"ρ {h.radius:.2f} m, a_y {h.lateral_accel:.2f}: β_r slip {math.degrees(h.beta_mujoco_slip):+.3f}°, "
              f"ST {math.degrees(h.beta_single_track):+.3f}°, rigid {math.degrees(h.beta_mujoco_rigid):+.3f}°")
        assert h.beta_mujoco_slip == pytest.approx(h.beta_single_track, rel=0.10)  # measured +0.3 and +0.5 % (5.5 % low
        # before issue 21: each wheel was 9 % stiff, its own mass on the knuckle side of the spring)
        assert abs(h.beta_mujoco_rigid) < 0.1 * abs(h.beta_single_track)
    # 1.02° per m/s² (REFERENCE.md): at the lane's typical a_y the slip car's course is ~1° off its heading
    assert math.degrees(abs(rows[0].beta_single_track)) == pytest.approx(1.02 * rows[0].lateral_accel, rel=0.01)
    assert bicycle.steady_state_rear_sideslip(rows[1].lateral_accel) > bicycle.steady_state_rear_sideslip(
        rows[0].lateral_accel)
