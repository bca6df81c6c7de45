"""The MuJoCo physics robot behind the :class:`Backend` interface.

The model (``mujoco_model.py``) is built from the robot profile: same tree and joint axes as
the URDF, the profile's masses, position servos with the EX-106+'s stiffness, stall torque
and back-EMF through the gears, box feet on a floor plane, an IMU on the torso and a touch
sensor per sole. Each :meth:`PhysicsBackend.step` sets the joint goals and advances the
simulation by ``dt_s`` in substeps of ``timestep_s``; the engine may run it faster than real
time (``simulated_time = True``).

Within a tick the goal moves linearly from the previous tick's goal to the new one over the
substeps. A step would hit the stiff geared servos with kp x (goal change) of torque every
tick (tens of N m on the dual-servo joints at walking speed), which the real servos' motor
inductance, internal gear backlash and compliance smooth out; with steps the simulated robot
shakes at the tick rate.
``goal_ramp=False`` keeps the steps.

What a measurement holds, and how it is obtained:

- position_rad: the joint angles (Table 2.1 convention = MuJoCo joint angles).
- current_a: estimated like ``kinematics.actuators.joint_current``: each servo draws its
  standby current plus |its motor torque| / k_t, the motor torque being the actuator's
  (clamped) torque plus the back-EMF damping term (both are the motor in this model).
- gyro_rad_s, accel_m_s2: the IMU site's gyro and accelerometer (specific force: +9.81 z at
  rest) in the torso frame (x forward, y left, z up), optionally with white noise.
- torso_quat_wxyz, torso_position_m: the free pelvis body (MuJoCo's wxyz order).
- cop_m: centre of pressure on the floor, sum f_z p / sum f_z over the soles, each sole's
  load read by MuJoCo's contact sensor (:func:`centre_of_pressure`, the rule a rollout uses
  too); None when the feet carry less than ``airborne_force_n``. foot_force_n: each sole's
  touch sensor (normal force).
- fallen: torso tilt past ``fall_tilt_rad`` or pelvis below ``fall_height_fraction`` of its
  height at open; latched until the next :meth:`open`.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import mujoco
import numpy as np

from ...kinematics.profile import RobotProfile, default_profile
from .base import Backend, BackendError, BackendFault, JointCommand, Measurement
from .mujoco_model import ModelOptions, build_model, tilt_rad


@dataclass(frozen=True)
class PhysicsOptions:
    """The simulated robot's sensing and its fall rule (the model itself: :class:`ModelOptions`).

    seed: seeds the IMU noise (the physics itself is deterministic). gyro_noise_rad_s,
    accel_noise_m_s2: white noise std added to the IMU readings (0: none). settle_s: time the
    robot is left to settle in :meth:`PhysicsBackend.open` [s]. push_duration_s: window an
    impulse from :meth:`PhysicsBackend.push` is spread over [s]. fall_tilt_rad,
    fall_height_fraction: the fall thresholds. airborne_force_n: below this total foot load there
    is no COP [N]. goal_ramp: see the module doc.
    """

    seed: int = 0
    gyro_noise_rad_s: float = 0.0
    accel_noise_m_s2: float = 0.0
    settle_s: float = 0.5
    push_duration_s: float = 0.1
    fall_tilt_rad: float = math.radians(45.0)
    fall_height_fraction: float = 0.6
    airborne_force_n: float = 1.0
    goal_ramp: bool = True

    def __post_init__(self):
        for key, ok in (("gyro_noise_rad_s", self.gyro_noise_rad_s >= 0),
                        ("accel_noise_m_s2", self.accel_noise_m_s2 >= 0),
                        ("settle_s", self.settle_s >= 0), ("push_duration_s", self.push_duration_s > 0),
                        ("fall_tilt_rad", 0 < self.fall_tilt_rad <= math.pi),
                        ("fall_height_fraction", 0 < self.fall_height_fraction < 1),
                        ("airborne_force_n", self.airborne_force_n >= 0)):
            if not ok:
                raise BackendError(f"{key}: {getattr(self, key)!r} is out of range")


class PhysicsBackend(Backend):
    """A simulated robot in MuJoCo.

    profile: the robot (default CHARLI-2). model_options: the MuJoCo model
    (:class:`ModelOptions`: timestep, floor friction, ...). options: sensing and the fall rule
    (:class:`PhysicsOptions`).
    """

    name = "physics"
    simulated_time = True

    def __init__(self, profile: RobotProfile | None = None, model_options: ModelOptions | None = None,
                 options: PhysicsOptions | None = None):
        self.profile = profile or default_profile()
        model = model_options or ModelOptions()
        if not model.timestep_s > 0 or not model.floor_friction >= 0:
            raise BackendError(f"model_options: timestep_s must be > 0 and floor_friction >= 0, got {model}")
        self.model_options = model
        self.physics = options or PhysicsOptions()
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._index = None
        self._rng = np.random.default_rng(self.physics.seed)
        self._pending_impulse = np.zeros(3)
        self._push_lock = threading.Lock()  # push() may come from another thread than step()
        self._push_force = np.zeros(3)
        self._push_steps_left = 0
        self._time_debt_s = 0.0
        self._stand_height_m = float("nan")
        self._fallen = False
        self._goal = np.zeros((2, 6))
        # kinematics.actuators.joint_current's constants: current = standby + |tau| amp_per_nm
        acts = self.profile.actuators
        self._standby_a = np.array([a.servos * a.servo.standby_current_a for a in acts])
        self._amp_per_nm = np.array([1.0 / (a.gear_ratio * a.servo.torque_constant_nm_per_a) for a in acts])

    # --- life cycle ------------------------------------------------------------------------
    def open(self, stand_rad: np.ndarray) -> Measurement:
        """Place the robot standing on the floor at ``stand_rad`` (2, 6) [rad], let it settle."""
        stand = np.asarray(stand_rad, dtype=float)
        if stand.shape != (2, 6) or not np.isfinite(stand).all():
            raise BackendError(f"stand_rad must be a finite (2, 6) array, got shape {stand.shape}")
        if self.model is None:
            try:
                self.model, self._index = build_model(self.profile, self.model_options)
            except (ValueError, mujoco.FatalError) as e:
                raise BackendError(f"cannot build the MuJoCo model of {self.profile.name}: {e}") from e
            # ctrl[u] drives (leg, joint) ravel index _ctrl_order[u]
            self._ctrl_order = np.argsort(self._index.actuator_id.ravel())
        if self.data is None:
            self.data = mujoco.MjData(self.model)
        m, d, ix = self.model, self.data, self._index
        mujoco.mj_resetData(m, d)
        self._rng = np.random.default_rng(self.physics.seed)
        lo, hi = self.profile.joint_min_rad, self.profile.joint_max_rad
        self._goal = np.clip(stand, lo, hi)
        d.qpos[ix.qpos_adr] = self._goal
        d.qpos[0:3] = [0.0, 0.0, self.profile.leg_length_m]
        d.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
        mujoco.mj_kinematics(m, d)
        # Lower the pelvis until the lowest sole corner touches the floor (z = 0).
        d.qpos[2] -= min(_box_min_z(d, m, g) for g in ix.foot_geoms)
        d.ctrl[ix.actuator_id] = self._goal
        mujoco.mj_forward(m, d)
        with self._push_lock:
            self._pending_impulse = np.zeros(3)
        self._push_steps_left = 0
        self._push_force = np.zeros(3)
        d.xfrc_applied[:] = 0.0
        self._time_debt_s = 0.0
        self._fallen = False
        n = int(round(self.physics.settle_s / m.opt.timestep))
        if n:
            mujoco.mj_step(m, d, nstep=n)
        d.time = 0.0  # time_s counts from the end of open
        self._stand_height_m = float(d.qpos[2])
        return self._measure([])

    def step(self, cmd: JointCommand, dt_s: float) -> Measurement:
        """Set the goals and advance the simulation by ``dt_s`` [s] (whole timesteps; the
        remainder is carried to the next tick so sim time follows the ticks)."""
        if self.data is None:
            raise BackendError("the physics backend is not open")
        m, d, ix = self.model, self.data, self._index
        faults: list[BackendFault] = []
        goal = np.asarray(cmd.goal_rad, dtype=float)
        if goal.shape != (2, 6):
            raise BackendError(f"goal_rad must be (2, 6), got {goal.shape}")
        bad = ~np.isfinite(goal)
        if bad.any():  # hold the previous goal of those joints rather than feed NaN to the solver
            faults.append(BackendFault("bad_goal", f"{int(bad.sum())} non-finite joint goals held at their last value"))
            goal = np.where(bad, self._goal, goal)
        previous = self._goal
        self._goal = np.clip(goal, self.profile.joint_min_rad, self.profile.joint_max_rad)

        with self._push_lock:
            pending, self._pending_impulse = self._pending_impulse, np.zeros(3)
        if pending.any():
            steps = max(1, int(round(self.physics.push_duration_s / m.opt.timestep)))
            remaining = self._push_force * self._push_steps_left * m.opt.timestep  # of a push still under way
            self._push_force = (pending + remaining) / (steps * m.opt.timestep)  # exact, whole steps
            self._push_steps_left = steps

        self._time_debt_s += float(dt_s)
        n = int(math.floor(self._time_debt_s / m.opt.timestep + 1e-9))
        self._time_debt_s -= n * m.opt.timestep
        if n:
            # The goal moves linearly from the last tick's to this tick's over the substeps
            # (see the module doc: a step into the stiff geared servos is a torque hammer).
            w = np.arange(1, n + 1)[:, None] / n if self.physics.goal_ramp else np.ones((n, 1))
            start, delta = previous.ravel()[self._ctrl_order], (self._goal - previous).ravel()[self._ctrl_order]
            substep_ctrl = start + w * delta  # (n, nu)
        for k in range(n):
            d.ctrl[:] = substep_ctrl[k]
            if self._push_steps_left:
                d.xfrc_applied[ix.pelvis_body, :3] = self._push_force  # at the torso's COM
                self._push_steps_left -= 1
            mujoco.mj_step(m, d)
            if not self._push_steps_left and self._push_force.any():
                d.xfrc_applied[ix.pelvis_body, :3] = 0.0  # the window is over
                self._push_force = np.zeros(3)
        if not np.isfinite(d.qpos).all():
            faults.append(BackendFault("sim_unstable", "the simulation diverged (non-finite state)"))
        return self._measure(faults)

    def close(self, release: bool = False) -> None:
        """Drop the simulation state (the model is kept for a later :meth:`open`)."""
        self.data = None
        self._push_steps_left = 0
        with self._push_lock:
            self._pending_impulse = np.zeros(3)

    def push(self, impulse_n_s: np.ndarray) -> None:
        """Apply ``impulse_n_s`` (3,) [N s] (world frame) to the torso, starting with the next
        step and spread over ``push_duration_s`` (a shove, as in Fig. 7.15)."""
        j = np.asarray(impulse_n_s, dtype=float).reshape(3)
        if not np.isfinite(j).all():
            raise BackendError(f"impulse must be finite, got {j}")
        with self._push_lock:
            self._pending_impulse = self._pending_impulse + j

    def describe(self) -> dict:
        out = {
            "name": self.name,
            "engine": f"MuJoCo {mujoco.__version__}",
            "profile": self.profile.name,
            "timestep_s": self.model_options.timestep_s,
            "floor_friction": self.model_options.floor_friction,
            "total_mass_kg": self.profile.total_mass_kg,
            "push_duration_s": self.physics.push_duration_s,
            "compliance_slope_ticks": self.model_options.compliance_slope_ticks,
            "contact_timeconst_s": self.model_options.contact_timeconst_s,
            "goal_ramp": self.physics.goal_ramp,
        }
        if self.model is not None:
            out["model_mass_kg"] = float(self.model.body_mass.sum())
        return out

    # --- measurement ---------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self.data is not None

    def _measure(self, faults: list[BackendFault]) -> Measurement:
        d, ix = self.data, self._index
        position = d.qpos[ix.qpos_adr]
        # Motor torque = the clamped P term + the back-EMF term (the joint damping): the current
        # of kinematics.actuators.joint_current, n standby + |tau| / (r k_t), constants hoisted.
        tau_motor = d.actuator_force[ix.actuator_id] + d.qfrc_damper[ix.dof_adr]
        current = self._standby_a + np.abs(tau_motor) * self._amp_per_nm
        sensors = d.sensordata
        gyro = sensors[ix.gyro_adr:ix.gyro_adr + 3].copy()
        accel = sensors[ix.accel_adr:ix.accel_adr + 3].copy()
        if self.physics.gyro_noise_rad_s:
            gyro += self._rng.normal(0.0, self.physics.gyro_noise_rad_s, 3)
        if self.physics.accel_noise_m_s2:
            accel += self._rng.normal(0.0, self.physics.accel_noise_m_s2, 3)
        quat = d.qpos[3:7].copy()
        pos = d.qpos[0:3].copy()
        if not self._fallen and fallen_mask(quat[None], pos[None], self._stand_height_m, self.physics)[0]:
            self._fallen = True
        return Measurement(
            time_s=float(d.time), position_rad=position, current_a=current, gyro_rad_s=gyro, accel_m_s2=accel,
            torso_quat_wxyz=quat, torso_position_m=pos, cop_m=self._centre_of_pressure(),
            foot_force_n=sensors[ix.touch_adr], fallen=self._fallen, faults=faults,
        )

    def _centre_of_pressure(self) -> np.ndarray | None:
        """(2,) world x, y of the COP of the foot-floor contacts [m], or None if unloaded
        (:func:`centre_of_pressure` on this step's sensors)."""
        cop = centre_of_pressure(self.data.sensordata[None], self._index, self.physics.airborne_force_n)[0]
        return None if np.isnan(cop[0]) else cop


def sole_loads(sensordata: np.ndarray, ix) -> tuple[np.ndarray, np.ndarray]:
    """Each sole's floor load from (K, nsensordata) rows: its normal force (K, 2) [N] and its
    centre of pressure (K, 2, 2) world x, y [m]. A sole off the floor has force 0.

    MuJoCo's contact sensor (reduce="netforce") gives the net foot-floor force F and torque
    tau about the centroid c of the contact points weighted by their force *norms*; the COP
    is the point of the floor plane where the moment's horizontal part vanishes:
    x = c_x - tau_y / F_z, y = c_y + tau_x / F_z (weighting by the norms alone would put it
    up to ~0.6 mm off while the sole pushes sideways).
    """
    contact = np.stack([sensordata[:, a:a + 10] for a in ix.contact_adr], axis=1)  # found, force, torque, pos
    found = contact[:, :, 0] > 0
    f_z, tau, c = contact[:, :, 3], contact[:, :, 4:7], contact[:, :, 7:9]
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = c + np.stack([-tau[..., 1], tau[..., 0]], axis=-1) / f_z[..., None]
    cop = np.where(found[..., None], cop, 0.0)
    return np.abs(f_z) * found, cop  # the floor's normal is z


def centre_of_pressure(sensordata: np.ndarray, ix, airborne_force_n: float) -> np.ndarray:
    """(K, 2) world x, y of the centre of pressure of both soles [m], NaN where they carry less
    than ``airborne_force_n`` [N]: sum f_z p / sum f_z over the soles (on a level floor the
    tangential forces add no moment about a floor point)."""
    fz, cop = sole_loads(sensordata, ix)
    total = fz.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (fz[:, :, None] * cop).sum(axis=1) / total[:, None]
    out[~(total >= airborne_force_n)] = np.nan
    return out


def fallen_mask(quat_wxyz: np.ndarray, pelvis_m: np.ndarray, stand_height_m: float,
                options: PhysicsOptions) -> np.ndarray:
    """The fall rule on (K,) samples: the torso tilted past ``fall_tilt_rad`` (from the
    quaternion's R[2, 2] = 1 - 2 (x^2 + y^2)), the pelvis below ``fall_height_fraction`` of its
    settled height, or a non-finite state. (K,) bool."""
    q = np.asarray(quat_wxyz, dtype=float)
    p = np.asarray(pelvis_m, dtype=float)
    zz = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    with np.errstate(invalid="ignore"):
        tilted = zz < math.cos(options.fall_tilt_rad)
        low = p[:, 2] < options.fall_height_fraction * stand_height_m
    return tilted | low | ~np.isfinite(p).all(axis=1) | ~np.isfinite(q).all(axis=1)


def fall_kind(quat_wxyz: np.ndarray, pelvis_m: np.ndarray, stand_height_m: float, options: PhysicsOptions) -> str:
    """How a fallen sample fell: "tilted forward / backward / left / right" (where the torso's
    z axis leans, in the torso's own heading), "sank" (the pelvis low, upright) or "diverged"."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    if not (np.isfinite(pelvis_m).all() and np.isfinite(quat_wxyz).all()):
        return "diverged"
    if tilt_rad(np.array([w, x, y, z])) <= options.fall_tilt_rad:
        return "sank"
    zx, zy = 2 * (x * z + w * y), 2 * (y * z - w * x)  # R[:, 2]'s horizontal part (world)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    forward = zx * math.cos(yaw) + zy * math.sin(yaw)
    left = -zx * math.sin(yaw) + zy * math.cos(yaw)
    if abs(forward) >= abs(left):
        return "tilted forward" if forward > 0 else "tilted backward"
    return "tilted left" if left > 0 else "tilted right"


def _box_min_z(d: mujoco.MjData, m: mujoco.MjModel, geom: int) -> float:
    """Lowest world z of a box geom's corners [m]."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    corners = d.geom_xpos[geom] + (signs * m.geom_size[geom]) @ d.geom_xmat[geom].reshape(3, 3).T
    return float(corners[:, 2].min())
