"""The ``stl`` training world: `pgmj.reference.single_track`'s saturating single track behind the car's lane and race."""

import math

import numpy as np
import pytest

from pgmj.reference import limit, single_track
from pgmj.reference.bicycle import G
from pgmj.tasks import bicycle, load
from pgmj.tasks.base import PhysicsBlowupWarning

CAR = bicycle.CAR
MODEL = bicycle.MODELS["stl"]


def drive(physics, steps, steer, accel, speed):
    """The task's commands, one control step each: φ_ref, a and the drive servo's mid-step reference (the task's
    ramp of s_ref by a, `pgmj.tasks.f1tenth.servo_references`); the planar state after each."""
    substeps = round(0.02 / physics.timestep())
    out = []
    for k in range(steps):
        physics.command(steer[k], accel[k], speed + 0.5 * accel[k] * 0.02)
        speed += accel[k] * 0.02
        physics.step(substeps)
        out.append(physics.planar_state())
    return np.array(out), substeps


def test_the_world_steps_single_track_simulate():
    """The same inputs through the world (`BicyclePhysics("stl")`) and `single_track.simulate` at the world's
    substep: 3 s from 2.5 m/s, throttle then brake, the steering swept to full lock both ways (into the
    saturated range and a spin). The planar states agree to 1e-6 (m, rad, m/s, rad/s): rounding (s_ref from its
    mid-step value, the world's time from its substeps) grown through the spin."""
    steps = 150
    t = np.arange(steps) * 0.02
    steer = CAR.steer_max * np.clip(np.sin(2.2 * t) * 1.6, -1, 1)
    accel = np.where(t < 1.0, 1.5, np.where(t < 2.0, 0.0, -1.5))
    physics = bicycle.BicyclePhysics("stl").env(0)
    physics.place(0.0, 0.0, 0.0, 2.5, steer[0])
    world, substeps = drive(physics, steps, steer, accel, 2.5)
    start = single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, 2.5)), steer[0], CAR)
    run = single_track.simulate(start, np.repeat(accel, substeps), np.repeat(steer, substeps), physics.timestep(),
                                CAR, "linear")[substeps::substeps]
    reference = np.array(MODEL.planar(run.T, None)).T
    error = np.abs(world - reference).max(axis=0)
    beta = np.abs(single_track.rear_sideslip(run, CAR)).max()
    print("max |world − single_track.simulate| (x, y, θ, ẋ, ẏ, θ̇):", " ".join(f"{e:.2g}" for e in error),
          f"; max rear sideslip {beta:.2f} rad (saturation at 1/C_Sr = {1 / CAR.C_Sr:.2f})")
    assert beta > 1 / CAR.C_Sr and error.max() < 1e-6


def cog_acceleration(physics, speed, seconds=3.0):
    """The skid pad at full lock and constant speed: the CoG's acceleration magnitude (m/s²) of each control step,
    from its velocity's change (the rear axle's planar velocity plus r·l_r across the heading)."""
    def cog_velocity():
        _, _, theta, vx, vy, r = physics.planar_state()
        return np.array((vx - r * CAR.lr * math.sin(theta), vy + r * CAR.lr * math.cos(theta)))

    physics.place(0.0, 0.0, 0.0, speed, CAR.steer_max)
    substeps, previous, out = round(0.02 / physics.timestep()), cog_velocity(), []
    for _ in range(int(seconds / 0.02)):
        physics.command(CAR.steer_max, 0.0, speed)
        physics.step(substeps)
        velocity = cog_velocity()
        out.append(float(np.linalg.norm(velocity - previous)) / 0.02)
        previous = velocity
    return max(out)


def test_the_skid_pad_saturates_where_the_linear_single_track_keeps_growing():
    """Full lock held at 1.5 to 5 m/s: the largest CoG acceleration of ``stl`` stays under μ·g (its axles' forces
    are capped at μ·F_z, the loads sum to m·g) and levels off near the rigid car's full-lock limit
    (`pgmj.reference.limit.full_lock_coulomb_limit`, 0.90·μ·g), where ``st``'s grows as v²; in the linear range
    (1.5 m/s, 0.29·μ·g) the two agree within 5%."""
    speeds = (1.5, 2.5, 3.0, 4.0, 5.0)
    peak = {model: [cog_acceleration(bicycle.BicyclePhysics(model).env(0), s) for s in speeds] for model in ("st", "stl")}
    mu_g, coulomb = CAR.mu * G, min(limit.full_lock_coulomb_limit(CAR)) * CAR.mu * G
    print(f"μ·g {mu_g:.2f} m/s², full-lock Coulomb limit {coulomb:.2f} m/s²")
    for k, s in enumerate(speeds):
        print(f"{s:.1f} m/s: max |a_CoG| st {peak['st'][k]:6.2f}, stl {peak['stl'][k]:6.2f} m/s²")
    assert max(peak["stl"]) <= mu_g
    assert all(0.95 * coulomb <= a for a in peak["stl"][2:])  # at the limit from 3 m/s on
    assert peak["stl"][-1] <= 1.1 * peak["stl"][2] and peak["st"][-1] >= 2 * mu_g
    assert peak["stl"][0] == pytest.approx(peak["st"][0], rel=0.05)


@pytest.mark.parametrize("speed", [2.0, 4.0])
def test_the_lane_speed_is_held_by_the_drive_servo(speed):
    """bicycle/lane on ``stl`` (a = 0, the drive servo at the lane's speed): the car's speed stays within 1% of the
    lane's under bang-bang steering, though each turn's front force drags it (F_yf·sin δ)."""
    env = load("bicycle", "lane", task_kwargs={"model": "stl", "speed": speed, "random": 0})
    timestep, speeds = env.reset(), []
    while not timestep.last():
        e_psi, e_psi_dot = timestep.observation["state"][2:]
        timestep = env.step(int(e_psi + 0.1 * e_psi_dot > 0))
        speeds.append(env.physics.speed())
    error = max(abs(s - speed) for s in speeds) / speed
    print(f"{speed} m/s: {len(speeds)} steps, max |s − s_lane|/s_lane = {error:.2%}")
    assert error < 0.01 and len(speeds) > 50


def test_the_race_speed_follows_the_task_reference_and_a_blowup_ends_with_discount_0():
    """bicycle/race on ``stl``: throttle from rest, the speed tracks the task's s_ref (the MuJoCo car's drive servo);
    a state that stops being finite ends the episode with discount 0."""
    env = load("bicycle", "race", task_kwargs={"model": "stl", "random": 0})
    env.reset()
    for _ in range(50):
        env.step(np.array([2.0, 0.0]))
    print(f"after 1 s at 2 m/s²: speed {env.physics.speed():.4f} m/s, s_ref {env.task.speed_reference:.4f} m/s")
    assert env.physics.speed() == pytest.approx(env.task.speed_reference, abs=0.02)
    env.physics.place(0.0, 0.0, math.nan, 1.0, 0.0)
    with pytest.warns(PhysicsBlowupWarning, match="equations"):  # the MuJoCo car's rule: it warns
        timestep = env.step(np.array([0.0, 0.0]))
    assert timestep.last() and timestep.discount == 0.0 and timestep.reward == 0.0
