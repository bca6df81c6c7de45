"""A set walked in physics with no Python per physics step: ``mujoco.rollout`` on the bridge's
MuJoCo robot.

The robot is the physics backend's (``hardware/backends/physics.py``): the same model, the
same servo model (position actuators with the EX-106+ stiffness, stall torque and back-EMF),
the same start (:meth:`PhysicsBackend.open`: placed on the floor, settled at the stand pose)
and the same control: each tick's goal (:func:`~gaitdeck.hardware.played_goals.played_goals`,
the engine's sequence) reached by a linear ramp over the tick's substeps, as
:meth:`PhysicsBackend.step` does it. Because that control is open loop for a set without gyro
gains, a whole rollout is a control array handed to ``mujoco.rollout`` in chunks of
``chunk_s``: between chunks the fallen ones stop and a cancelled rollout ends. (Across a chunk boundary
the solver's warm start is its thread's last, so a chunked rollout agrees with one continuous
run to the solver's tolerance, ~1e-7 m over 9 s, rather than to rounding.) With gyro gains
(section 4.4) the stabiliser needs each tick's gyro, so the chunk is one tick.

A batch of :class:`Variant` rolls out together, one model per variant (friction or masses
scaled), a delayed control (servo latency), a push on the torso (``xfrc_applied`` in the
control, as :meth:`PhysicsBackend.push`). ``tests/hardware/test_physics_rollout.py`` checks a
rollout against the engine's own tick-by-tick loop on the backend.

What is recorded, once per tick (the end of its last substep), is the :class:`Trace`.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from typing import Callable

import mujoco
import mujoco.rollout
import numpy as np

from ..kinematics.errors import GaitdeckError
from ..kinematics.profile import RobotProfile
from .backends.base import BackendError
from .backends.mujoco_model import ModelOptions
from .backends.physics import PhysicsBackend, _box_min_z, PhysicsOptions, centre_of_pressure, fall_kind, fallen_mask, sole_loads
from .played_goals import PlayedGoals
from .stabiliser import StabiliserGains, stabiliser_offsets

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED


@dataclass(frozen=True)
class Variant:
    """One way the model or the control differs from nominal (all 1 / 0: the nominal robot).

    friction_scale: the sole-floor friction x this. mass_scale: every body's mass and inertia
    x this. latency_ticks: the servos act on each goal this many ticks late. push_n_s: an
    impulse (3,) [N s] on the torso's COM in the world frame, starting at ``push_at_s`` [s from
    the start command], spread over the backend's ``push_duration_s``.
    """

    name: str = "nominal"
    friction_scale: float = 1.0
    mass_scale: float = 1.0
    latency_ticks: int = 0
    push_n_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    push_at_s: float = 0.0

    def __post_init__(self):
        for key, ok in (("friction_scale", self.friction_scale > 0), ("mass_scale", self.mass_scale > 0),
                        ("latency_ticks", 0 <= self.latency_ticks <= 10), ("push_at_s", self.push_at_s >= 0),
                        ("push_n_s", len(self.push_n_s) == 3 and all(map(math.isfinite, self.push_n_s)))):
            if not ok:
                raise ValueError(f"variant {self.name!r}: {key} {getattr(self, key)!r} is out of range")

    @property
    def model_key(self) -> tuple[float, float]:
        return (self.friction_scale, self.mass_scale)


NOMINAL = Variant()


@dataclass(frozen=True, eq=False)
class Trace:
    """One variant's rollout, sampled at the end of each tick k = 1..K (K <= the ticks played;
    fewer when it fell and ``stop_on_fall``).

    time_s (K,) [s from the start command]; pelvis_m (K, 3), torso_quat_wxyz (K, 4): the free
    pelvis; com_m (K, 3): the whole robot's COM; foot_m (K, 2, 3): each foot frame's origin
    (the sole, Eq. 2.9); foot_yaw_rad (K, 2): its heading; foot_force_n (K, 2): each sole's
    net floor force (normal part); cop_m (K, 2): the centre of pressure of both soles (NaN when
    the feet carry less than ``airborne_force_n``); torque_nm (K, 2, 6): each joint's servo
    torque at the tick's end (P term + back-EMF: what the backend's current measures);
    torque_peak_nm (K, 2, 6): its largest magnitude over the tick's substeps; fallen_at_s: when the fall rule first held, or None.
    """

    variant: Variant
    time_s: np.ndarray
    pelvis_m: np.ndarray
    torso_quat_wxyz: np.ndarray
    com_m: np.ndarray
    foot_m: np.ndarray
    foot_yaw_rad: np.ndarray
    foot_force_n: np.ndarray
    cop_m: np.ndarray
    torque_nm: np.ndarray
    torque_peak_nm: np.ndarray
    fallen_at_s: float | None
    fall_kind: str | None = None
    stand_height_m: float = float("nan")

    @property
    def walked(self) -> bool:
        return self.fallen_at_s is None


@dataclass(frozen=True)
class RolloutSettings:
    """How the rollouts run: the model and sensing (as the physics backend takes them), the
    chunk between fall checks [s], the threads of one ``mujoco.rollout`` call, and whether a
    fallen variant stops early."""

    model: ModelOptions = field(default_factory=ModelOptions)
    physics: PhysicsOptions = field(default_factory=PhysicsOptions)
    chunk_s: float = 1.0
    threads: int = 1
    stop_on_fall: bool = True


class Cancelled(GaitdeckError):
    """The caller's ``cancelled()`` said stop (a newer change superseded this rollout)."""


class PhysicsRobot:
    """The physics backend's robot, opened at a stand pose, ready to roll out played goals.

    Build one per profile and settings and keep it (building the model is the slow part).
    """

    def __init__(self, profile: RobotProfile, settings: RolloutSettings | None = None):
        self.profile = profile
        self.settings = settings or RolloutSettings()
        self.backend = PhysicsBackend(profile, self.settings.model, self.settings.physics)
        self._models: dict[tuple[float, float], mujoco.MjModel] = {}
        self._datas: list[mujoco.MjData] = []

    def _start(self, stand_rad: np.ndarray) -> np.ndarray:
        """The state after :meth:`PhysicsBackend.open` at ``stand_rad``: the robot settled."""
        self.backend.open(stand_rad)
        m, d = self.backend.model, self.backend.data
        state = np.empty(mujoco.mj_stateSize(m, _FULL))
        mujoco.mj_getState(m, d, state, _FULL)
        return state

    def _model(self, variant: Variant) -> mujoco.MjModel:
        key = variant.model_key
        if key not in self._models:
            base = self.backend.model
            m = copy.deepcopy(base)
            if variant.friction_scale != 1.0:
                ix = self.backend._index
                for g in (ix.floor_geom, *ix.foot_geoms):
                    m.geom_friction[g, 0] = base.geom_friction[g, 0] * variant.friction_scale
            if variant.mass_scale != 1.0:
                m.body_mass[:] = base.body_mass * variant.mass_scale
                m.body_inertia[:] = base.body_inertia * variant.mass_scale
            self._models[key] = m
        return self._models[key]

    def _data(self, n: int) -> list[mujoco.MjData]:
        while len(self._datas) < n:
            self._datas.append(mujoco.MjData(self.backend.model))
        return self._datas[:n]

    def rollout(self, played: PlayedGoals, variants: tuple[Variant, ...] = (NOMINAL,),
                cancelled: Callable[[], bool] | None = None, join: "Join | None" = None) -> list[Trace]:
        """Each variant walks ``played`` from the settled stand pose (or, with ``join``, from
        that state at that tick: joining the gait mid-way); one :class:`Trace` each.

        Raises :class:`Cancelled` if ``cancelled()`` turns true (checked between chunks).
        """
        if not variants:
            raise ValueError("variants: at least one is needed")
        state0 = self._start(played.goal_rad[0])  # builds the model on the first call
        m0 = self.backend.model
        dt = 1.0 / played.rate_hz
        substeps = int(round(dt / m0.opt.timestep))
        if substeps < 1 or abs(substeps * m0.opt.timestep - dt) > 1e-9:
            raise BackendError(f"the tick ({dt:g} s) must be a whole number of physics steps "
                               f"({m0.opt.timestep:g} s)")
        stand_height = self.backend._stand_height_m
        gyro0 = self.backend.data.sensordata[self.backend._index.gyro_adr:][:3].copy()  # open()'s measurement
        ix = self.backend._index
        models = [self._model(v) for v in variants]
        recorder = _Recorder(m0, ix, self.backend, variants, played, substeps, stand_height, gyro0)
        ticks_total = played.goal_rad.shape[0] - 1
        chunk = 1 if played.stabilised else max(1, int(round(self.settings.chunk_s * played.rate_hz)))
        alive = list(range(len(variants)))
        done = 0
        if join is not None:
            if not 0 <= join.tick < ticks_total or join.state.shape != state0.shape:
                raise ValueError(f"join: tick {join.tick} must be in [0, {ticks_total}) with a state of {state0.shape}")
            state0, done = join.state, join.tick
        state = np.tile(state0, (len(variants), 1))
        goal_prev = np.tile(played.goal_rad[done], (len(variants), 1, 1))  # the last goal each variant was sent
        controls = _Controls(m0, ix, played, substeps, self.settings.physics.push_duration_s, variants)
        while done < ticks_total and alive:
            if cancelled is not None and cancelled():
                raise Cancelled("a newer rollout superseded this one")
            n = min(chunk, ticks_total - done)
            if played.stabilised:
                goals = np.stack([self._stabilised_goal(played, done + 1, recorder.gyro(v), goal_prev[v])
                                  for v in alive])[:, None]
            else:
                goals = None
            ctrl = controls.chunk(alive, done, n, goals, goal_prev)
            out_state, out_sensor = mujoco.rollout.rollout(
                [models[v] for v in alive], self._data(max(1, min(self.settings.threads, len(alive)))),
                state[alive], ctrl, control_spec=_CONTROL)
            for row, v in enumerate(alive):
                recorder.take(v, done, n, state[v], out_state[row], out_sensor[row])
                state[v] = out_state[row, -1]
                goal_prev[v] = goals[row, -1] if goals is not None else played.goal_rad[done + n]
            done += n
            if self.settings.stop_on_fall:
                alive = [v for v in alive if recorder.fallen_at[v] is None]
        return recorder.traces()

    def _stabilised_goal(self, played: PlayedGoals, k: int, gyro: np.ndarray | None, last: np.ndarray) -> np.ndarray:
        """Tick k's goal with the stabiliser's offsets from the last tick's gyro, then the
        engine's clamp (``Engine.tick``)."""
        gains = played.gains[k]
        offsets = stabiliser_offsets(gyro, StabiliserGains(*map(float, gains))) if np.any(gains) else 0.0
        want = played.desired_rad[k] + offsets
        vmax_dt = np.broadcast_to(self.profile.max_joint_speed_rad_s * played.speed_limit_fraction, (2, 6)) / played.rate_hz
        step = np.clip(want - last, -vmax_dt, vmax_dt)
        return np.clip(last + step, self.profile.joint_min_rad, self.profile.joint_max_rad)


    def state_in_motion(self, played: PlayedGoals, tick: int, pelvis_rot: np.ndarray,
                        pelvis_velocity_m_s: np.ndarray, yaw_rate_rad_s: float) -> np.ndarray:
        """A full physics state joining the gait at ``tick``: the joints at that tick's goals
        moving at their rate, the pelvis at ``pelvis_rot`` (3, 3) moving at
        ``pelvis_velocity_m_s`` (3,) and turning at ``yaw_rate_rad_s``, lowered until the
        lowest sole corner is on the floor. The servos start undeflected (no load taken)."""
        if self.backend.model is None:
            self._start(played.goal_rad[0])
        m, ix = self.backend.model, self.backend._index
        d = mujoco.MjData(m)
        g = played.goal_rad
        k0, k1 = max(tick - 1, 0), min(tick + 1, g.shape[0] - 1)
        d.qpos[ix.qpos_adr] = g[tick]
        d.qvel[ix.dof_adr] = (g[k1] - g[k0]) / ((k1 - k0) / played.rate_hz)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(pelvis_rot, dtype=float).ravel())
        d.qpos[0:3] = [0.0, 0.0, self.profile.leg_length_m]
        d.qpos[3:7] = quat
        d.qvel[0:3] = pelvis_velocity_m_s
        d.qvel[3:6] = pelvis_rot.T @ np.array([0.0, 0.0, yaw_rate_rad_s])  # the free joint's rate: body frame
        mujoco.mj_kinematics(m, d)
        d.qpos[2] -= min(_box_min_z(d, m, g_) for g_ in ix.foot_geoms)
        d.ctrl[ix.actuator_id] = g[tick]
        mujoco.mj_forward(m, d)
        state = np.empty(mujoco.mj_stateSize(m, _FULL))
        mujoco.mj_getState(m, d, state, _FULL)
        state[0] = tick / played.rate_hz
        return state


@dataclass(frozen=True, eq=False)
class Join:
    """Start a rollout from ``state`` (a full physics state) at ``tick`` of the played goals."""

    tick: int
    state: np.ndarray


class _Controls:
    """The control array of a chunk: ctrl (each substep's goal, ramped from the last tick's
    goal as ``PhysicsBackend.step`` does) and ``xfrc_applied`` (a push's force on the torso)."""

    def __init__(self, model, ix, played: PlayedGoals, substeps: int, push_duration_s: float, variants):
        self.nu, self.nbody, self.ix = model.nu, model.nbody, ix
        self.order = np.argsort(ix.actuator_id.ravel())  # ctrl[u] = (leg, joint) ravel index order[u]
        self.played, self.substeps, self.variants = played, substeps, variants
        self.ramp = np.arange(1, substeps + 1)[:, None] / substeps  # (S, 1)
        self.timestep = model.opt.timestep
        self.push_steps = max(1, int(round(push_duration_s / model.opt.timestep)))

    def chunk(self, alive, done, n, goals, goal_prev) -> np.ndarray:
        """(len(alive), n x substeps, nu + 6 nbody) for ticks done+1 .. done+n."""
        s = self.substeps
        out = np.zeros((len(alive), n * s, self.nu + 6 * self.nbody))
        for row, v in enumerate(alive):
            var = self.variants[v]
            if goals is not None:
                tick_goals = goals[row]
                prev = goal_prev[v][None]
            else:
                k = np.arange(done + 1, done + n + 1) - var.latency_ticks
                tick_goals = self.played.goal_rad[np.maximum(k, 0)]
                prev = self.played.goal_rad[np.maximum(k - 1, 0)][:1]
            g = tick_goals.reshape(n, 12)[:, self.order]
            start = np.concatenate([prev.reshape(1, 12)[:, self.order], g[:-1]])
            out[row, :, :self.nu] = (start[:, None, :] + self.ramp[None] * (g - start)[:, None, :]).reshape(n * s, -1)
            if any(var.push_n_s):
                first = int(round(var.push_at_s / self.timestep)) - done * s  # step index within the chunk
                lo, hi = max(first, 0), min(first + self.push_steps, n * s)
                if lo < hi:
                    force = np.asarray(var.push_n_s) / (self.push_steps * self.timestep)
                    col = self.nu + 6 * self.ix.pelvis_body
                    out[row, lo:hi, col:col + 3] = force
        return out


class _Recorder:
    """Reads each tick's end from the rollout's states and sensors into :class:`Trace` rows."""

    def __init__(self, model, ix, backend: PhysicsBackend, variants, played: PlayedGoals, substeps, stand_height,
                 gyro0: np.ndarray):
        self.m, self.ix, self.variants, self.played, self.s = model, ix, variants, played, substeps
        self.options = backend.physics
        self.stand_height = stand_height
        self.rows: list[list[dict]] = [[] for _ in variants]
        self.fallen_at: list[float | None] = [None] * len(variants)
        self.fall_kind: list[str | None] = [None] * len(variants)
        self.dof = ix.dof_adr.ravel()
        self.damping = model.dof_damping[self.dof].reshape(2, 6)
        self._gyro: list[np.ndarray] = [gyro0] * len(variants)

    def gyro(self, v: int) -> np.ndarray:
        return self._gyro[v]

    def take(self, v: int, done: int, n: int, first: np.ndarray, states: np.ndarray, sensors: np.ndarray) -> None:
        """Tick rows from one chunk: ``first`` the state it started from, ``states`` and
        ``sensors`` the rollout's output (each step's sensors are of the state before it)."""
        m, ix, s = self.m, self.ix, self.s
        nq = m.nq
        ends = np.arange(1, n + 1) * s - 1  # the last substep of each tick
        st, se = states[ends], sensors[ends]
        qpos = st[:, 1:1 + nq]
        before = np.concatenate([first[None], states[:-1]])  # the state each step's forward pass saw
        qvel = before[:, 1 + nq:1 + nq + m.nv][:, self.dof].reshape(-1, 2, 6)
        # torque per substep: the actuator's force + the back-EMF damping -b qdot (the backend's sum)
        tau = sensors[:, ix.torque_adr.ravel()].reshape(-1, 2, 6) - self.damping * qvel
        peak = np.abs(tau).reshape(n, s, 2, 6).max(axis=1)
        end = tau[ends]
        fz, _ = sole_loads(se, ix)
        cop = centre_of_pressure(se, ix, self.options.airborne_force_n)
        axis = np.stack([se[:, a:a + 3] for a in ix.foot_axis_adr], axis=1)
        rows = dict(
            time_s=(done + np.arange(1, n + 1)) / self.played.rate_hz,
            pelvis_m=qpos[:, 0:3], torso_quat_wxyz=qpos[:, 3:7],
            com_m=se[:, ix.com_adr:ix.com_adr + 3],
            foot_m=np.stack([se[:, a:a + 3] for a in ix.foot_position_adr], axis=1),
            foot_yaw_rad=np.arctan2(axis[:, :, 1], axis[:, :, 0]),
            foot_force_n=fz, cop_m=cop, torque_nm=end, torque_peak_nm=peak,
        )
        self._gyro[v] = se[-1, ix.gyro_adr:ix.gyro_adr + 3].copy()
        if self.fallen_at[v] is None:
            fallen = fallen_mask(rows["torso_quat_wxyz"], rows["pelvis_m"], self.stand_height, self.options)
            if fallen.any():
                first = int(np.argmax(fallen))
                self.fallen_at[v] = float(rows["time_s"][first])
                self.fall_kind[v] = fall_kind(rows["torso_quat_wxyz"][first], rows["pelvis_m"][first],
                                              self.stand_height, self.options)
        self.rows[v].append(rows)

    def traces(self) -> list[Trace]:
        out = []
        for v, var in enumerate(self.variants):
            parts = self.rows[v]
            cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}
            out.append(Trace(var, fallen_at_s=self.fallen_at[v], fall_kind=self.fall_kind[v],
                             stand_height_m=self.stand_height, **cat))
        return out


def default_threads() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


__all__ = ["Variant", "NOMINAL", "Trace", "RolloutSettings", "PhysicsRobot", "Join", "Cancelled"]
