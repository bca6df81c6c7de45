"""What the HTTP app and the dashboard share: one session, one profile, the preset store."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..kinematics.profile import RobotProfile
from .session import TuningSession

if TYPE_CHECKING:  # names only: the routers need none of viser, websockets or the store's files to load
    from ..gait.params import GaitParams
    from .dashboard import Dashboard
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
    robot: RobotLink | None = None  # made on first use if main did not
    security: Policy | None = None  # who may talk to the app (set by main)
    #: what POST /api/params/reset goes back to: the session's set and its name when the
    #: routers were installed (before anyone changed it)
    start_params: GaitParams | None = None
    start_name: str | None = None
    urdf: str | None = None  # the profile's URDF, made on the first GET /api/urdf
