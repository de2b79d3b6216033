"""The slip tyre's grip follows its load: each wheel's hinge spring set from its own normal force.

The slip car (``models/f1tenth_slip.xml``, `pgmj.reference.vehicle`) stands each wheel on a
compliant vertical hinge a trail t ahead of its contact, so that a lateral force F turns the
wheel by α = F·t/k. ST's tyre (f1tenth_gym, docs/REFERENCE.md) has C_α = μ·C_S·F_z per wheel:
its stiffness is proportional to the wheel's own load, so both wheels of an axle saturate
together at μ·F_z (the contact's friction cone). A spring fixed at the static load lets the
unloaded inner wheel saturate first (issue 21: a skid-pad plateau of 0.65 μg against the
Coulomb limit's 0.90).

`LoadFollowingTyre` keeps k = μ·C_S·t·(clip(F̄_z, F_min, F_max) − m_w·g) per wheel, once a control step, in the
model's own ``jnt_stiffness`` (per model: nothing process-wide such as ``mjcb_passive``):

- F_z is the wheel's ``touch`` sensor (``load_<wheel>``: the normal force of its contact,
  computed by MuJoCo inside ``mj_step``), read from the last physics substep, and F̄_z follows it
  through a first-order lag τ: F̄_z += min(Δt/τ, 1)·(F_z − F̄_z), Δt the simulated time since the
  last update (a spring set from the raw force pumps the wheels' vertical modes in a slide);
- μ·C_S·t, F_min, F_max and τ are the model's custom numerics ``slip_stiffness_per_newton_<wheel>``
  (`VehicleParameters.slip_hinge_stiffness_per_newton`, ``tyre_min_load``, ``tyre_max_load``,
  ``tyre_load_lag``; F_max keeps the explicit spring stable) and m_w·g (the wheel's weight: the spring
  carries only the part of the contact's lateral force that does not accelerate the wheel itself),
  so the model carries its tyre and a model without them (the rigid car) gets no tyre object.

`update` has one caller, the control step (`pgmj.tasks.base.MjStep.advance`, before the substeps), for the single
env and each env of the batch (`pgmj.tasks.vector`, a model copy an env); `reset` puts the springs back at an
episode's start (`pgmj.tasks.f1tenth.Physics.place`), undoing any update.
"""

import math

import numpy as np

from pgmj.reference.vehicle import F1TENTH

WHEELS = tuple(F1TENTH.wheel_positions())
NUMERIC = "slip_stiffness_per_newton_"
REVERSE_SPEED = 0.05  # m/s: the wheels' mean rim speed past which the hinges' axes move behind (reverse) or ahead
SPIN_SCALE = 2.0      # rad/s: below this spin the drag torque fades linearly to 0 (no chatter at rest)


class LoadFollowingTyre:
    """The four slip hinges' springs k = μ·C_S·t·(F̄_z − m_w·g) of one model and its data (raw mujoco structs)."""

    def __init__(self, model, data):
        sensors = [model.sensor(f"load_{w}") for w in WHEELS]
        adr = [int(s.adr[0]) for s in sensors]
        if adr != list(range(adr[0], adr[0] + len(WHEELS))):
            raise ValueError("the tyre's load sensors must be consecutive in sensordata")
        self._loads = data.sensordata[adr[0]:adr[0] + len(WHEELS)]  # a view: MjData's buffers do not move
        self._joints = [int(model.joint(f"slip_{w}").id) for w in WHEELS]
        self._stiffness = model.jnt_stiffness
        rows = [model.numeric(NUMERIC + w).data for w in WHEELS]
        self._per_newton = [float(r[0]) for r in rows]
        self._min_load, self._max_load = [float(r[1]) for r in rows], [float(r[2]) for r in rows]
        self._lag = float(rows[0][3])
        self._weight = [float(r[4]) for r in rows]
        self._static = [float(self._stiffness[j]) for j in self._joints]  # the generator's k at the static load
        self._data = data
        # the slide's drag and the reverse lock (models from issue 29 on: the numerics carry t, μ and R)
        self._drag = len(rows[0]) >= 8
        if self._drag:
            self._trail, self._mu, self._radius = float(rows[0][5]), float(rows[0][6]), float(rows[0][7])
            self._hinge_qpos = [int(model.jnt_qposadr[j]) for j in self._joints]
            self._spin_dof = [int(model.jnt_dofadr[model.joint(f"spin_{w}").id]) for w in WHEELS]
            self._anchor = model.jnt_pos  # the hinges' axes: ``trail`` ahead of the contact, or behind it reversing
        self.reset()

    @classmethod
    def of(cls, model, data):
        """The tyre of a model that carries one (its ``slip_stiffness_per_newton_*`` numerics), else None."""
        names = {model.numeric(i).name for i in range(model.nnumeric)}
        return cls(model, data) if all(NUMERIC + w in names for w in WHEELS) else None

    def reset(self):
        """The springs and the lagged loads at the static load (no contact has been measured yet)."""
        for j, k in zip(self._joints, self._static):
            self._stiffness[j] = k
        self._load = [k / c + w for k, c, w in zip(self._static, self._per_newton, self._weight)]
        self._time = self._data.time
        if self._drag:
            self._data.qfrc_applied[self._spin_dof] = 0.0
            self._set_trail(1.0)

    def update(self):
        """F̄_z moves toward the last substep's normal forces by min(Δt/τ, 1);
        k_i = μ·C_S·t·(clip(F̄_z,i, F_min, F_max) − m_w·g). Plain floats: four of them cost less than numpy's calls."""
        now = self._data.time
        gain = (now - self._time) / self._lag
        self._time = now
        if gain > 0.0:
            if gain > 1.0:
                gain = 1.0
            self._load = [f + gain * (z - f) for f, z in zip(self._load, self._loads.tolist())]
        stiffness = self._stiffness
        for j, f, c, lo, hi, w in zip(self._joints, self._load, self._per_newton, self._min_load, self._max_load,
                                      self._weight):
            stiffness[j] = c * ((lo if f < lo else hi if f > hi else f) - w)
        if self._drag:
            self._slide_drag()

    def _slide_drag(self):
        """The hinge turns the wheel into its own velocity, so the contact's force F_y stays square to it; a tyre's
        force is square to its knuckle, which adds a drag F_y·sin α along the wheel (α the hinge's angle). It is a
        torque R·F_y·sin α against the wheel's spin (the contact then carries it, inside its friction ellipse),
        F_y = min(μ·C_S·F̄_z·|α|, μ·F̄_z) (the contact's lateral force: the spring's k·α/t plus what accelerates the
        wheel's own mass), held until the next update. Reversing, the hinges' axes move behind the contacts
        (`_set_trail`)."""
        data, qpos, qvel, radius = self._data, self._data.qpos, self._data.qvel, self._radius
        spin = [float(qvel[d]) for d in self._spin_dof]
        rim = radius * sum(spin) / len(spin)
        if rim < -REVERSE_SPEED and self._sense > 0:
            self._set_trail(-1.0)
        elif rim > REVERSE_SPEED and self._sense < 0:
            self._set_trail(1.0)
        applied = data.qfrc_applied
        for adr, dof, omega, f, c, lo, hi in zip(self._hinge_qpos, self._spin_dof, spin, self._load, self._per_newton,
                                                 self._min_load, self._max_load):
            alpha = abs(float(qpos[adr]))
            force = min(c * (lo if f < lo else hi if f > hi else f) * alpha / self._trail, self._mu * f)
            roll = omega / SPIN_SCALE
            roll = -1.0 if roll < -1.0 else 1.0 if roll > 1.0 else roll
            applied[dof] = -roll * radius * force * math.sin(alpha)

    def _set_trail(self, sense):
        """The hinges' axes ``sense``·t ahead of the contacts: a caster trails its contact, stable, only when its axis
        leads in the direction of travel; reversing with the axis ahead it ran past its stops (the yaw rate 89 %
        above kinematic at −1 m/s, φ = 0.2), so the axis moves behind the contact while the wheels' mean rim speed
        is below −REVERSE_SPEED, and back above +REVERSE_SPEED (the wheel's position jumps by 2·t·sin α, at most
        5 mm at the stop). The spring, μ·C_S·t·F_z, is the same."""
        self._sense = sense
        for j in self._joints:
            self._anchor[j][0] = sense * self._trail

    def loads(self) -> np.ndarray:
        """The four wheels' normal forces F_z (N) of the last substep, in `WHEELS` order."""
        return self._loads.copy()

    def lagged_loads(self) -> np.ndarray:
        """F̄_z (N), the loads the springs follow now, in `WHEELS` order."""
        return np.array(self._load)

    def stiffness(self) -> np.ndarray:
        """The four slip hinges' springs now (N m/rad), in `WHEELS` order."""
        return self._stiffness[self._joints].copy()
