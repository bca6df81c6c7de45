"""The 3D view: the robot posed by FK over the cycle, and the analysis overlays.

One :class:`SceneView` holds every scene handle. ``draw(result, ...)`` replaces the per-cycle
overlays (feet paths, COM, ZMP, footprints, warning labels, comparison ghosts) by assigning
the props of existing nodes, so a redraw is a few dozen small update messages that the
caller sends in one ``server.atomic()`` batch. ``show_sample(i)`` moves what depends on the
current time: the robot, the support polygon and the ZMP point (coloured by the margin).

Everything is drawn for a browser without a GPU, which renders in software (SwiftShader) on
the CPU: plain triangle meshes (flat ribbons for paths and outlines, boxes for the robot's
links) rather than viser's fat lines, instanced meshes and grid shader; single-sided robot
boxes; a dot-and-cross ground grid instead of lines; one hemisphere light and the toon
material. Measured in headless Chromium (1280x720 page, the 3D view between the panels) on
the 2-core VM, the WebGL work of one frame of the whole scene: 34 ms with a line grid, the
default lights, standard material and double-sided robot; 28 ms now (20 when the other core
is free), of which ~14 ms is an empty viser scene. Each slider change is drawn in two frames
(viser applies the update in one and draws it in the next), so this is most of what the
server can do for the browser's latency.

Only the dashboard's render thread calls these methods (viser handles are not locked).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser

from ...gait.analysis import GaitResult
from ...kinematics.profile import LEGS, RobotProfile
from . import geometry as geo
from ._props import assign, show

ROOT = "/gaitdeck"
COM_COLOR = (240, 150, 30)
ZMP_MM_COLOR = (20, 160, 90)  # multi-mass ZMP (Eq. 4.3): the stability criterion
ZMP_LIPM_COLOR = (150, 70, 200)  # LIPM ZMP (Eq. 4.5)
GHOST_COLOR = (140, 140, 140)
COP_MEASURED_COLOR = (200, 40, 160)  # the physics walk's measured centre of pressure
COM_MEASURED_COLOR = (150, 90, 20)  # its measured COM on the ground
GRID_COLOR = (150, 150, 155)  # the 0.5 m crosses
GRID_DOT_COLOR = (196, 196, 200)  # the 0.1 m dots
INSIDE_COLOR = (30, 170, 80)
NEAR_EDGE_COLOR = (235, 160, 20)  # inside, but within NEAR_EDGE_M of the threshold
OUTSIDE_COLOR = (220, 40, 40)
NEAR_EDGE_M = 0.01
MAX_LABELS = 8
#: Warning labels: warnings closer than PLACE_RADIUS_M (x-y) share one label, at most
#: LABEL_MAX_LINES lines; labels within STACK_RADIUS_M of each other are stacked upwards,
#: LABEL_LINE_M a line (the 0.8 screen-scale font seen from about 2.5 m, with a margin).
PLACE_RADIUS_M = 0.1
STACK_RADIUS_M = 0.35
LABEL_LINE_M = 0.07
LABEL_MAX_LINES = 4
PATH_WIDTH = 0.009  # [m] drawn width of the paths
OUTLINE_WIDTH = 0.006
#: three.js MeshToonMaterial: lit by the hemisphere light alone it looks like the standard
#: (PBR) material without highlights, and its shader is cheaper per pixel in software.
MATERIAL = "toon3"
#: Robot parts drawn as one mesh each group (a mesh has one colour).
ROBOT_GROUPS = {
    "right_leg": (("right_thigh", "right_shin", "right_ankle"), (220, 70, 60)),
    "right_sole": (("right_sole",), (150, 45, 40)),
    "left_leg": (("left_thigh", "left_shin", "left_ankle"), (50, 110, 220)),
    "left_sole": (("left_sole",), (35, 70, 150)),
    "body": (("pelvis", "torso", "head", "upper_arm_left", "upper_arm_right", "forearm_left", "forearm_right"),
             (196, 198, 206)),
}


@dataclass
class Layers:
    """What the user chose to see (View tab)."""

    robot: bool = True
    robot_opacity: float = 0.6  # see-through by default: the ZMP and support polygon are under it
    zmp_multimass: bool = True
    zmp_lipm: bool = True
    com: bool = True
    ghosts: bool = True
    labels: bool = True
    physics: bool = True  # the measured COP and COM paths of the physics walk


def layout_labels(items: list[tuple[np.ndarray, str]], max_labels: int = MAX_LABELS,
                  place_radius_m: float = PLACE_RADIUS_M, stack_radius_m: float = STACK_RADIUS_M,
                  line_m: float = LABEL_LINE_M, max_lines: int = LABEL_MAX_LINES) -> list[tuple[np.ndarray, str]]:
    """Readable warning labels: ``items`` are (anchor (3,) [m], one-line text), most important
    first. Returns at most ``max_labels`` (position, text) labels, anchored at their bottom.

    Items within ``place_radius_m`` (x-y) of a place's first item join that place: one label,
    a line each, at most ``max_lines`` (the last says how many more). A place within
    ``stack_radius_m`` of a lower one starts above that one's text, so no two labels near each
    other cover each other. Places past ``max_labels`` are counted on the last label.
    """
    places: list[tuple[np.ndarray, list[str]]] = []
    for pos, text in items:
        pos = np.asarray(pos, dtype=float)
        for anchor, lines in places:
            if np.hypot(*(anchor[:2] - pos[:2])) <= place_radius_m:
                lines.append(text)
                break
        else:
            places.append((pos.copy(), [text]))
    dropped = max(0, len(places) - max_labels)
    places = places[:max_labels]
    if dropped:
        places[-1][1].append(f"+{dropped} more place{'s' if dropped > 1 else ''} with warnings")
    blocks = []
    for anchor, lines in places:
        if len(lines) > max_lines:
            lines = lines[:max_lines - 1] + [f"+{len(lines) - max_lines + 1} more here"]
        blocks.append((anchor, lines))
    out: list[tuple[np.ndarray, str]] = []
    spans: list[tuple[np.ndarray, float, float]] = []  # x-y anchor, bottom z, top z of placed labels
    for anchor, lines in sorted(blocks, key=lambda b: b[0][2]):
        z, height = float(anchor[2]), len(lines) * line_m
        moved = True
        while moved:  # rise above every nearby label it would cover
            moved = False
            for xy, bottom, top in spans:
                if np.hypot(*(xy - anchor[:2])) <= stack_radius_m and z < top and z + height > bottom:
                    z, moved = top, True
        spans.append((anchor[:2], z, z + height))
        out.append((np.array([anchor[0], anchor[1], z]), "\n".join(lines)))
    return out


_EMPTY_V = np.zeros((3, 3), np.float32)
_EMPTY_F = np.array([[0, 1, 2]], np.uint32)


def box_meshes(poses: geo.RobotPoses, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The boxes of the parts ``names`` at the (single) sample of ``poses``, as one mesh."""
    idx = [poses.names.index(n) for n in names if n in poses.names]
    if not idx:
        return _EMPTY_V, _EMPTY_F
    rot = geo.wxyz_to_rotation(poses.wxyzs[0, idx])  # (k, 3, 3)
    corners = geo.CUBE_VERTICES[None] * poses.scales[idx][:, None]  # (k, 8, 3)
    verts = np.einsum("kij,kvj->kvi", rot, corners) + poses.positions[0, idx][:, None]
    return verts.reshape(-1, 3).astype(np.float32), _box_faces(len(idx))


def _box_faces(k: int) -> np.ndarray:
    return (geo.CUBE_FACES[None] + (np.arange(k, dtype=np.uint32) * 8)[:, None, None]).reshape(-1, 3).astype(np.uint32)


class SceneView:
    def __init__(self, server: viser.ViserServer, profile: RobotProfile):
        self.server = server
        self.profile = profile
        self.layers = Layers()
        scene = server.scene
        scene.set_up_direction("+z")
        scene.world_axes.visible = False
        # One hemisphere light: no shadows, no environment map, no default directional
        # lights. Every light is paid per pixel of every lit mesh in software rendering
        # (shadows and the environment map were a third of the frame time; viser's two
        # default directional lights ~15 % more). The boxes still read as solids: faces
        # are shaded by how far they turn to the sky.
        scene.configure_default_lights(enabled=False, cast_shadow=False)
        scene.configure_environment_map(None)
        self.light = scene.add_light_hemisphere(f"{ROOT}/light", sky_color=(255, 255, 255),
                                                ground_color=(120, 120, 130), intensity=2.6)
        # The ground grid as a dot every 0.1 m and a small cross every 0.5 m: lines across
        # the view cost software WebGL a few ms a frame each (see geometry.GRID_X).
        self.grid_dots = scene.add_point_cloud(f"{ROOT}/ground/minor", geo.ground_dots(), colors=GRID_DOT_COLOR,
                                               point_size=0.006, point_shape="square", point_shading="flat")
        self.grid_major = self._mesh("ground/major", GRID_COLOR, geo.ribbon(geo.ground_crosses(), 0.004))
        self.feet = {leg: self._mesh(f"paths/feet_{leg}", geo.LEG_COLORS[leg]) for leg in LEGS}
        self.com = self._mesh("paths/com_ground", COM_COLOR)
        self.com_3d = self._mesh("paths/com", COM_COLOR)
        self.zmp_mm = self._mesh("paths/zmp_multimass", ZMP_MM_COLOR)
        self.zmp_lipm = self._mesh("paths/zmp_lipm", ZMP_LIPM_COLOR)
        self.outlines = {leg: self._mesh(f"footprints/outline_{leg}", geo.LEG_COLORS[leg]) for leg in LEGS}
        self.soles = {leg: self._mesh(f"footprints/{leg}", geo.LEG_COLORS[leg], opacity=0.22) for leg in LEGS}
        self.ghost_feet = self._mesh("ghost/feet", GHOST_COLOR, opacity=0.7, visible=False)
        self.ghost_zmp = self._mesh("ghost/zmp", GHOST_COLOR, opacity=0.7, visible=False)
        self.ghost_footprints = self._mesh("ghost/footprints", GHOST_COLOR, opacity=0.7, visible=False)
        self.support = self._mesh("now/support_polygon", INSIDE_COLOR)
        # the physics walk's measured paths (last cycle, in the plan's frame: physics_verdict)
        self.cop_measured = self._mesh("physics/cop", COP_MEASURED_COLOR, visible=False)
        self.com_measured = self._mesh("physics/com_ground", COM_MEASURED_COLOR, visible=False)
        self._physics_paths = None
        self.zmp_point = scene.add_icosphere(f"{ROOT}/now/zmp", radius=0.018, color=INSIDE_COLOR, subdivisions=2,
                                             material=MATERIAL, cast_shadow=False, receive_shadow=False)
        self.com_point = scene.add_icosphere(f"{ROOT}/now/com_ground", radius=0.012, color=COM_COLOR,
                                             subdivisions=2, material=MATERIAL, cast_shadow=False, receive_shadow=False)
        self.labels = [scene.add_label(f"{ROOT}/labels/{k}", "", visible=False, anchor="bottom-left",
                                       font_screen_scale=0.8) for k in range(MAX_LABELS)]
        # Closed boxes, wound outwards: front faces only. Double-sided see-through meshes
        # are drawn in two passes (back faces, then front), twice the cost in software.
        self.robot = {name: self._mesh(f"robot/{name}", color, flat=True, opacity=self.layers.robot_opacity,
                                       side="front")
                      for name, (_, color) in ROBOT_GROUPS.items()}
        self.result: GaitResult | None = None
        self._inside: int | None = None
        self._groups = None  # (part names, {robot group: (part indices, faces)})

    def _mesh(self, name: str, color, mesh: tuple[np.ndarray, np.ndarray] = (_EMPTY_V, _EMPTY_F), *,
              opacity: float | None = None, visible: bool = True, flat: bool = False,
              side: str = "double") -> viser.MeshHandle:
        vertices, faces = mesh
        return self.server.scene.add_mesh_simple(
            f"{ROOT}/{name}", vertices, faces, color=color, opacity=opacity, side=side, flat_shading=flat,
            material=MATERIAL, cast_shadow=False, receive_shadow=False, visible=visible)

    def nodes(self) -> list:
        """Every scene node this view draws (for the benchmark's empty-scene floor)."""
        out = [self.grid_dots, self.grid_major, self.com, self.com_3d, self.zmp_mm, self.zmp_lipm, self.ghost_feet,
               self.ghost_zmp, self.ghost_footprints, self.support, self.zmp_point, self.com_point,
               self.cop_measured, self.com_measured]
        for group in (self.feet, self.outlines, self.soles, self.robot):
            out += list(group.values())
        return out + list(self.labels)

    @staticmethod
    def _set_mesh(handle: viser.MeshHandle, mesh: tuple[np.ndarray, np.ndarray]) -> None:
        # faces first when growing, vertices first when shrinking, so no face indexes past
        # the vertices in between (both go in the same atomic batch anyway)
        verts, faces = mesh
        if len(verts) >= len(handle.vertices):
            assign(handle, "vertices", verts)
            assign(handle, "faces", faces)
        else:
            assign(handle, "faces", faces)
            assign(handle, "vertices", verts)

    def _ribbon(self, handle, segments: np.ndarray, width: float = PATH_WIDTH) -> None:
        self._set_mesh(handle, geo.ribbon(segments, width))

    def _path(self, handle, *paths: np.ndarray, width: float = PATH_WIDTH) -> None:
        self._set_mesh(handle, geo.strip([geo.path_points(p) for p in paths], width))

    # --- per result --------------------------------------------------------------------
    def draw(self, result: GaitResult, compare: GaitResult | None, error: dict | None, sample: int) -> None:
        """Replace every per-cycle overlay with those of ``result`` (call inside atomic())."""
        self.result = result
        lay = self.layers
        for li, leg in enumerate(LEGS):
            self._path(self.feet[leg], result.feet_in_world[li, :, :3] + [0, 0, 0.003])
            self._ribbon(self.outlines[leg], geo.footprint_outlines(result, leg, z=0.0025), OUTLINE_WIDTH)
            self._set_mesh(self.soles[leg], geo.footprint_mesh(result, leg))
        self._path(self.com, geo.lift(result.com[:, :2], 0.0045))
        self._path(self.com_3d, result.com, width=PATH_WIDTH * 0.8)
        self._path(self.zmp_mm, geo.lift(result.zmp_multimass, 0.005))
        self._path(self.zmp_lipm, geo.lift(result.zmp_lipm, 0.0055), width=PATH_WIDTH * 0.7)
        for handle, on in ((self.com, lay.com), (self.com_3d, lay.com), (self.com_point, lay.com),
                           (self.zmp_mm, lay.zmp_multimass),
                           (self.zmp_lipm, lay.zmp_lipm)):
            show(handle, on)
        opacity = None if lay.robot_opacity >= 0.99 else float(lay.robot_opacity)
        for handle in self.robot.values():
            show(handle, lay.robot)
            assign(handle, "opacity", opacity)
        self._draw_ghosts(compare)
        self._draw_labels(result, error)
        self._inside = None
        self.show_sample(sample)

    def draw_physics(self, report: dict | None) -> None:
        """The measured COP and COM (ground) paths of the physics walk of the set drawn, beside
        the predicted ZMP and COM; hidden when there is none (yet) or the layer is off."""
        comparison = None if report is None else (report.get("result") or {}).get("comparison")
        paths = None
        if comparison is not None and comparison is self._physics_paths:
            visible = self.layers.physics
            show(self.cop_measured, visible)
            show(self.com_measured, visible)
            return
        if comparison:
            cop = np.array([p for p in comparison["cop_path_m"] if p[0] is not None], dtype=float).reshape(-1, 2)
            com = np.array(comparison["com_path_m"], dtype=float)[:, :2]
            paths = (cop, com) if len(cop) > 1 else None
        visible = paths is not None and self.layers.physics
        show(self.cop_measured, visible)
        show(self.com_measured, visible)
        if paths is None:
            return
        self._physics_paths = comparison
        self._path(self.cop_measured, geo.lift(paths[0], 0.0065), width=PATH_WIDTH * 0.6)
        self._path(self.com_measured, geo.lift(paths[1], 0.006), width=PATH_WIDTH * 0.6)

    def _draw_ghosts(self, compare: GaitResult | None) -> None:
        visible = compare is not None and self.layers.ghosts
        for h in (self.ghost_feet, self.ghost_zmp, self.ghost_footprints):
            show(h, visible)
        if compare is None:
            return
        self._path(self.ghost_feet, *(compare.feet_in_world[li, :, :3] + [0, 0, 0.002] for li in range(2)),
                   width=PATH_WIDTH * 0.7)
        self._path(self.ghost_zmp, geo.lift(compare.zmp_multimass, 0.004), width=PATH_WIDTH * 0.7)
        self._ribbon(self.ghost_footprints, geo.footprint_outlines(compare, z=0.0015), OUTLINE_WIDTH * 0.8)

    def _draw_labels(self, result: GaitResult, error: dict | None) -> None:
        """A label where each located warning happens (and where the current set fails)."""
        items = []
        if error is not None:
            what = error.get("field") or (f"{error['leg']} leg" if error.get("leg") else "")
            items.append((self._where(result, error.get("time_s"), error.get("leg"), "error"),
                          f"✗ cannot analyse{': ' + what if what else ''}"))
        seen = set()
        for w in result.warnings:
            if w.time_s is None or (w.code, w.leg, w.joint) in seen:
                continue
            seen.add((w.code, w.leg, w.joint))
            who = " ".join(x for x in (w.leg, (w.joint or "").replace("_", " ")) if x)
            mark = "✗" if w.severity == "error" else "⚠"
            items.append((self._where(result, w.time_s, w.leg, w.code),
                          f"{mark} {w.code.replace('_', ' ')}{' · ' + who if who else ''} · t = {w.time_s:.2f} s"))
        errors_first = [it for it in items if it[1].startswith("✗")] + [it for it in items if not it[1].startswith("✗")]
        placed = layout_labels(errors_first, len(self.labels))
        for k, label in enumerate(self.labels):
            if k < len(placed) and self.layers.labels:
                pos, text = placed[k]
                assign(label, "text", text)
                label.position = tuple(float(v) for v in pos)
                show(label, True)
            else:
                show(label, False)

    @staticmethod
    def _where(result: GaitResult, time_s, leg, code: str) -> np.ndarray:
        n = len(result.time_s)
        i = 0 if time_s is None else int(round(float(time_s) / result.dt_s)) % n
        if code.startswith("zmp") or code == "no_support":
            return np.array([*result.zmp_multimass[i], 0.02])
        if leg in LEGS:
            return result.feet_in_world[LEGS.index(leg), i, :3] + [0, 0, 0.12]
        return np.array([*result.com[i, :2], 0.05])

    # --- per animation frame -------------------------------------------------------------
    def show_sample(self, sample: int) -> None:
        """Move the robot, the support polygon and the ZMP point to sample ``sample``."""
        r = self.result
        if r is None:
            return
        sample %= len(r.time_s)
        parts = geo.robot_parts(r, self.profile, [sample])
        verts = geo.box_vertices(parts)  # (K, 8, 3): every box in one go
        if self._groups is None or self._groups[0] != parts.names:
            self._groups = (parts.names, {name: (idx, _box_faces(len(idx))) for name, (members, _) in ROBOT_GROUPS.items()
                                          for idx in [[parts.names.index(m) for m in members if m in parts.names]]})
        for name, (idx, faces) in self._groups[1].items():
            self._set_mesh(self.robot[name], (verts[idx].reshape(-1, 3), faces) if idx else (_EMPTY_V, _EMPTY_F))
        margin, threshold = float(r.margin_multimass[sample]), r.options.zmp_margin_threshold_m
        inside = 0 if margin < threshold else (1 if margin < threshold + NEAR_EDGE_M else 2)
        self._ribbon(self.support, geo.hull_loop(r.support_hull[sample], z=0.006), 0.012)
        self.zmp_point.position = (float(r.zmp_multimass[sample, 0]), float(r.zmp_multimass[sample, 1]), 0.012)
        self.com_point.position = (float(r.com[sample, 0]), float(r.com[sample, 1]), 0.01)
        if inside != self._inside:  # coloured by the margin: outside / near the edge / inside
            color = (OUTSIDE_COLOR, NEAR_EDGE_COLOR, INSIDE_COLOR)[inside]
            self.support.color = color
            self.zmp_point.color = color
            self._inside = inside
