"""What the HTTP app and the dashboard share: one session, one profile, the preset store."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..kinematics.profile import RobotProfile
from .session import TuningSession


@dataclass
class AppContext:
    """Long-lived resources of one ``gaitdeck serve`` process (opened in the app's lifespan)."""

    profile: RobotProfile
    session: TuningSession
    data_dir: Path
    store: object = None  # server.store.PresetStore, set by main
    dashboard: object = None  # server.dashboard.Dashboard, or None (API only, e.g. in tests)
    robot: object = None  # server.robot_link.RobotLink (made on first use if main did not)
    security: object = None  # server.security.Policy: who may talk to the app (set by main)
    extras: dict = field(default_factory=dict)
