"""A test double for the engine's state machine: a robot whose joints are exactly at the goals.

It is not a stand-in for a real backend (the servo-sim and physics backends are tested on
their own and end to end); it isolates the engine's logic from servo and contact dynamics.
"""

from __future__ import annotations

import numpy as np

from gaitdeck.hardware.backends.base import Backend, BackendFault, JointCommand, Measurement


class IdealBackend(Backend):
    name = "ideal"
    simulated_time = True

    def __init__(self):
        self.time_s = 0.0
        self.goals: list[np.ndarray] = []
        self.fault_next: list[BackendFault] = []
        self.fallen = False
        self.gyro = np.zeros(3)
        self.opened = 0
        self.closed = False

    def open(self, stand_rad):
        self.opened += 1
        self.fallen = False
        self.goals.append(np.array(stand_rad, dtype=float))
        return self._m(stand_rad)

    def step(self, cmd: JointCommand, dt_s: float):
        self.time_s += dt_s
        self.goals.append(cmd.goal_rad.copy())
        return self._m(cmd.goal_rad)

    def _m(self, q):
        faults, self.fault_next = self.fault_next, []
        return Measurement(self.time_s, np.array(q, dtype=float), np.zeros((2, 6)), gyro_rad_s=self.gyro.copy(),
                           fallen=self.fallen, faults=faults)

    def close(self, release=False):
        self.closed = True
