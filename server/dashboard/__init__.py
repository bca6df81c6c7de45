"""The live 3D dashboard (viser): the robot walking over its footprints, a slider for every
gait parameter, the analysis overlays, plots and the status verdict, all bound to the one
shared tuning session. ``Dashboard`` is what ``server.main.build`` creates."""

from .core import Dashboard

__all__ = ["Dashboard"]
