"""What the HTTP app and the dashboard share: one session, one profile, the preset store."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..kinematics.profile import RobotProfile
from .session import TuningSession

if TYPE_CHECKING:  # names only: the routers need none of viser, websockets or the store's files to load
    from ..gait.params import GaitParams
    from .dashboard import Dashboard
    from .physics_service import PhysicsService
    from .robot_link import RobotLink
    from .security import Policy
    from .store import PresetStore


@dataclass
class AppContext:
    """Long-lived resources of one ``gaitdeck serve`` process (opened in the app's lifespan)."""

    profile: RobotProfile
    session: TuningSession
    data_dir: Path
    store: PresetStore | None = None  # opened by main (``server.files.store_of`` opens it if not)
    dashboard: Dashboard | None = None  # None: API only (e.g. in tests)
    robot: RobotLink | None = None  # made by :meth:`robot_link`, on first use
    physics: PhysicsService | None = None  # the physics worker (None: physics off)
    security: Policy | None = None  # who may talk to the app (set by main)
    #: what POST /api/params/reset goes back to: the session's set and its name when the
    #: routers were installed (before anyone changed it)
    start_params: GaitParams | None = None
    start_name: str | None = None
    urdf: str | None = None  # the profile's URDF, made on the first GET /api/urdf
    _robot_lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def robot_link(self) -> RobotLink:
        """The one robot link, made on first use (by main, a route or the robot panel, whichever
        comes first; the API and viser call from threads of their own)."""
        with self._robot_lock:
            if self.robot is None:
                from .robot_link import RobotLink

                self.robot = RobotLink(self.profile, self.data_dir,
                                       on_change=getattr(self.dashboard, "robot_changed", None))
            return self.robot
