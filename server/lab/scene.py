"""The 3D scene of one lab tab: terrain, robot, forces, support polygon, margins, trajectories.

Meshes are sent once. The floating base is one frame (``/robot/base``) posed in the world; the 24
leg parts are eight batched meshes under it (:class:`~server.lab.legs.LegParts`), posed in body
coordinates. A playback frame assigns positions and orientations of existing nodes (and the points
of the overlay line sets); only a new run (terrain, trajectories) or new robot geometry adds nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
import viser

from hexlab.meshes import body_meshes, leg_meshes
from hexlab.robot import Robot, book_robot
from server.lab.legs import LegParts
from server.lab.run import LEG_COLORS, RunView

TERRAIN_COLOR = (178, 166, 142)
GRID_COLOR = (120, 112, 96)
FOOTHOLD_COLOR = (176, 150, 112)
TRUNK_COLOR = (58, 66, 82)
PAYLOAD_COLOR = (226, 150, 52)
LINK_COLOR = (214, 218, 224)
COXA_COLOR = (92, 100, 116)
POLYGON_COLOR = (40, 110, 220)
TIPPING_COLOR = (235, 30, 40)
EDGE_COLOR = (245, 140, 20)
COM_COLOR = (25, 25, 25)
ZMP_COLOR = (210, 40, 200)
GROUND_LIFT = 0.002
"""Overlays on the ground are drawn this far above it (m) so they are not hidden in the surface."""


@dataclass
class Display:
    """What the scene shows; ``force_scale`` is metres of arrow per newton."""

    forces: bool = True
    pyramids: bool = False
    polygon: bool = True
    com: bool = True
    trajectories: bool = True
    grid: bool = True
    shadows: bool = False
    legend: bool = True
    force_scale: float = 0.006


def _robot_key(robot: Robot) -> str:
    """What the meshes depend on: trunk, payload and link geometry (not masses or limits)."""
    parts = [
        robot.trunk.model_dump_json(),
        robot.coxa.model_dump_json(),
        robot.femur.model_dump_json(),
        robot.tibia.model_dump_json(),
        str(robot.pad_diameter),
    ]
    return "|".join(parts)


class LabScene:
    """Scene nodes of one client and the per-frame update of their poses."""

    def __init__(self, scene: viser.SceneApi, robot: Robot) -> None:
        self.scene = scene
        self.display = Display()
        self._terrain_key: tuple[str, tuple[float, ...]] | None = None
        self._robot_key: str | None = None
        self._view: RunView | None = None
        self._frame = -1
        self.base: viser.FrameHandle | None = None
        self.legs: LegParts | None = None
        self.payload: viser.MeshHandle | None = None
        self.terrain: viser.MeshHandle | None = None
        self.grid_lines: viser.LineSegmentsHandle | None = None
        self.trajectories: viser.LineSegmentsHandle | None = None
        self.footholds: viser.MeshHandle | None = None
        self.binding_labels: dict[str, viser.LabelHandle] = {}
        self._binding_shown: str | None = None

        scene.set_up_direction("+z")
        scene.configure_default_lights(enabled=True, cast_shadow=self.display.shadows)
        scene.configure_environment_map("studio", environment_intensity=0.35)
        scene.set_background_image(_sky(), format="png")
        self.floor = scene.add_grid(
            "/floor",
            width=12.0,
            height=12.0,
            cell_size=0.1,
            section_size=0.5,
            cell_color=(215, 215, 215),
            section_color=(170, 170, 170),
            position=(0.0, 0.0, -0.03),
            shadow_opacity=0.15,
        )
        self._build_robot(robot)
        self.arrows = [
            scene.add_arrows(
                f"/overlay/force{i + 1}",
                np.zeros((1, 2, 3)),
                LEG_COLORS[i],
                shaft_radius=0.0045,
                head_radius=0.010,
                head_length=0.02,
                visible=False,
            )
            for i in range(6)
        ]
        self.pyramids = scene.add_line_segments(
            "/overlay/pyramids",
            np.zeros((48, 2, 3)),
            np.repeat(np.repeat(LEG_COLORS, 8, axis=0)[:, None], 2, axis=1),
            thickness=0.0015,
            visible=False,
        )
        self.polygon = scene.add_line_segments("/overlay/polygon", np.zeros((6, 2, 3)), POLYGON_COLOR, thickness=0.003)
        self.tip_polygon = scene.add_line_segments(
            "/overlay/tipping_polygon", np.zeros((6, 2, 3)), TIPPING_COLOR, thickness=0.006, visible=False
        )
        self.edge = scene.add_line_segments(
            "/overlay/edge", np.zeros((1, 2, 3)), EDGE_COLOR, thickness=0.006, visible=False
        )
        self.com_marker = scene.add_icosphere("/overlay/com", radius=0.008, color=COM_COLOR, cast_shadow=False)
        self.com_drop = scene.add_line_segments(
            "/overlay/com_drop", np.zeros((1, 2, 3)), (90, 90, 90), thickness=0.0012
        )
        self.zmp = scene.add_icosphere("/overlay/zmp", radius=0.007, color=ZMP_COLOR, cast_shadow=False, visible=False)

    # -- building --------------------------------------------------------------------------------
    def _build_robot(self, robot: Robot) -> None:
        """Add the trunk, payload and 24 leg parts once (again only if the geometry changes)."""
        key = _robot_key(robot)
        if key == self._robot_key:
            return
        self._robot_key = key
        scene = self.scene
        self.base = scene.add_frame("/robot/base", show_axes=False)
        shown = robot if robot.payload is not None else robot.model_copy(update={"payload": book_robot().payload})
        body = body_meshes(shown)
        _mesh(scene, "/robot/base/trunk", body["trunk"], TRUNK_COLOR, opacity=0.55)
        self.payload = None
        if "payload" in body:
            self.payload = _mesh(scene, "/robot/base/payload", body["payload"], PAYLOAD_COLOR)
        self.legs = LegParts(
            scene,
            "/robot/base",
            {side: leg_meshes(robot, side) for side in ("left", "right")},
            lambda leg, part: {"coxa": COXA_COLOR, "footpad": _rgb(LEG_COLORS[leg])}.get(part, LINK_COLOR),
        )
        self._frame = -1

    def set_robot(self, robot: Robot, payload: bool) -> None:
        """Rebuild the robot if its geometry changed; show the payload only if carried."""
        self._build_robot(robot)
        if self.payload is not None:
            self.payload.visible = payload

    def set_run(self, view: RunView) -> None:
        """Swap in a new run: terrain (if it changed), foot trajectories, then pose the current frame."""
        old = self._view
        self._view = view
        self.set_robot(view.plan.robot, view.scenario.robot.payload)
        self._update_terrain(view)
        if old is None or old.plan is not view.plan:
            self._update_trajectories(view)
            self._update_footholds(view)
        if old is None or old.binding is not view.binding:
            self._update_binding_labels(view)
        self._frame = -1

    def _update_binding_labels(self, view: RunView) -> None:
        """Drop the old run's labels of binding constraints: a frame shows the label of its own set
        beside the support polygon, made the first time a frame needs it (labels cannot change
        their text, so each is made once per run)."""
        for label in self.binding_labels.values():
            label.remove()
        self.binding_labels = {}
        self._binding_shown = None

    def _binding_label(self, text: str) -> viser.LabelHandle:
        """The (hidden) label of one set of binding constraints of the run on screen."""
        label = self.binding_labels.get(text)
        if label is None:
            name = f"/overlay/binding_{len(self.binding_labels)}"
            label = self.binding_labels[text] = self.scene.add_label(name, f"binding: {text}", visible=False)
        return label

    def _update_terrain(self, view: RunView) -> None:
        key = (view.scenario.terrain.model_dump_json(), view.bounds)
        if key == self._terrain_key:
            return
        self._terrain_key = key
        terrain = view.plan.terrain
        x0, x1, y0, y1 = view.bounds
        kind = view.scenario.terrain.kind
        resolution = 0.02 if kind in ("rough", "heightmap") else 0.05
        mesh = terrain.mesh((x0, x1), (y0, y1), resolution=resolution, thickness=0.02)
        self.terrain = self.scene.add_mesh_simple(
            "/terrain/mesh",
            np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.uint32),
            color=TERRAIN_COLOR,
            flat_shading=kind == "stairs",
            cast_shadow=False,
            receive_shadow=True,
        )
        self.grid_lines = self.scene.add_line_segments(
            "/terrain/grid",
            _surface_grid(terrain, view.bounds),
            GRID_COLOR,
            thickness=0.0012,
            visible=self.display.grid,
        )
        zmin = float(np.min(mesh.vertices[:, 2]))
        self.floor.position = (0.0, 0.0, zmin - 0.005)

    def _update_footholds(self, view: RunView) -> None:
        """Method I gives the ground only at the footholds (book §3.2.4): show each one as a pad
        standing on the terrain plane, so the feet visibly land on the uneven ground."""
        if view.scenario.terrain.landing_heights is None:
            if self.footholds is not None:
                self.footholds.remove()
                self.footholds = None
            return
        world = view.plan.terrain.orientation
        starts = view.contact & ~np.roll(view.contact, 1, axis=0)
        starts[0] = view.contact[0]
        points = view.feet[starts] @ world  # each support's foothold, in G
        pads = [
            trimesh.creation.box(
                extents=(0.05, 0.05, max(z, 0.0) + 0.004),
                transform=trimesh.transformations.translation_matrix((x, y, max(z, 0.0) / 2 - 0.002)),
            )
            for x, y, z in points
        ]
        mesh = trimesh.util.concatenate(pads)
        assert isinstance(mesh, trimesh.Trimesh)  # boxes concatenate to one mesh
        vertices = np.asarray(mesh.vertices) @ world.T
        self.footholds = self.scene.add_mesh_simple(
            "/terrain/footholds",
            vertices.astype(np.float32),
            np.asarray(mesh.faces, np.uint32),
            color=FOOTHOLD_COLOR,
            flat_shading=True,
            cast_shadow=False,
            receive_shadow=True,
        )

    def _update_trajectories(self, view: RunView) -> None:
        step = max(1, view.n // 400)
        pts = view.feet[::step]
        if len(pts) < 2:
            pts = view.feet
        seg = np.stack([pts[:-1], pts[1:]], axis=2)  # (m-1, 6, 2, 3)
        seg = seg.transpose(1, 0, 2, 3).reshape(-1, 2, 3)
        light = (0.55 * LEG_COLORS + 0.45 * 255).astype(np.uint8)
        colors = np.repeat(light, len(pts) - 1, axis=0)[:, None, :].repeat(2, axis=1)
        self.trajectories = self.scene.add_line_segments(
            "/overlay/trajectories", seg.astype(np.float32), colors, thickness=0.0015, visible=self.display.trajectories
        )

    # -- display options -------------------------------------------------------------------------
    def set_display(self, **changes: object) -> None:
        for name, value in changes.items():
            setattr(self.display, name, value)
        d = self.display
        if self.trajectories is not None:
            self.trajectories.visible = d.trajectories
        if self.grid_lines is not None:
            self.grid_lines.visible = d.grid
        self.floor.visible = d.grid
        if "shadows" in changes:
            self.scene.configure_default_lights(enabled=True, cast_shadow=d.shadows)
        self._frame = -1
        if self._view is not None:
            self.show(self._view.frame_at(self._time), force=True)

    # -- per frame -------------------------------------------------------------------------------
    _time: float = 0.0

    def show_time(self, time_s: float) -> int:
        """Pose the frame at ``time_s`` of the current run; returns its index."""
        self._time = time_s
        if self._view is None:
            return -1
        k = self._view.frame_at(time_s)
        self.show(k)
        return k

    def show(self, k: int, force: bool = False) -> None:
        """Pose robot and overlays at step ``k``: property updates of existing nodes only."""
        view = self._view
        if view is None or (k == self._frame and not force):
            return
        self._frame = k
        d = self.display
        assert self.base is not None
        self.base.position = view.base_pos[k]
        self.base.wxyz = view.base_wxyz[k]
        assert self.legs is not None
        self.legs.pose(view.link_pos[k], view.link_wxyz[k])

        feet, contact = view.feet[k], view.contact[k]
        forces = view.forces[k] if view.forces is not None else None
        for i, arrow in enumerate(self.arrows):
            on = d.forces and forces is not None and bool(contact[i]) and float(np.linalg.norm(forces[i])) > 1e-6
            if on and forces is not None:
                arrow.points = np.array([[feet[i], feet[i] + forces[i] * d.force_scale]], dtype=np.float32)
            arrow.visible = on

        self.pyramids.visible = d.pyramids
        if d.pyramids:
            self.pyramids.points = _pyramids(view, k, d.force_scale).astype(np.float32)

        hull = view.support(k)
        lift = view.normals[k] * GROUND_LIFT
        tipping = view.tipping is not None and bool(view.tipping[k])
        shown, hidden = (self.tip_polygon, self.polygon) if tipping else (self.polygon, self.tip_polygon)
        hidden.visible = False
        if d.polygon and len(hull) >= 2:
            ring = feet[hull] + lift[hull]
            seg = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
            seg = np.concatenate([seg, np.repeat(seg[-1:], 6 - len(seg), axis=0)]) if len(seg) < 6 else seg[:6]
            shown.points = seg.astype(np.float32)
            shown.visible = True
        else:
            shown.visible = False

        edge_on = False
        if d.polygon and view.edges is not None and not tipping:
            a, b = (int(v) for v in view.edges[k])
            if 1 <= a <= 6 and 1 <= b <= 6 and a != b:
                self.edge.points = np.array(
                    [[feet[a - 1] + 2 * lift[a - 1], feet[b - 1] + 2 * lift[b - 1]]], np.float32
                )
                edge_on = True
        self.edge.visible = edge_on

        text = str(view.binding[k]) if view.binding is not None and d.polygon and len(hull) >= 2 else None
        if text != self._binding_shown and self._binding_shown in self.binding_labels:
            self.binding_labels[self._binding_shown].visible = False
        if text:
            label = self._binding_label(text)
            label.position = feet[hull].mean(axis=0) + 12 * lift[hull].mean(axis=0)
            label.visible = True
        self._binding_shown = text

        com = view.com[k]
        if d.com:
            ground = np.array([com[0], com[1], view.ground_z(k, com[:2]) + GROUND_LIFT])
            self.com_marker.position = ground
            self.com_drop.points = np.array([[com, ground]], dtype=np.float32)
        self.com_marker.visible = d.com
        self.com_drop.visible = d.com
        zmp_on = False
        if d.com and view.zmp is not None and np.all(np.isfinite(view.zmp[k])):
            xy = view.zmp[k]
            self.zmp.position = (float(xy[0]), float(xy[1]), view.ground_z(k, xy) + GROUND_LIFT)
            zmp_on = True
        self.zmp.visible = zmp_on


def legend_html() -> str:
    """A compact key to the 3D view's overlays, drawn in their own colours."""

    def css(color: tuple[int, ...]) -> str:
        return f"rgb({color[0]},{color[1]},{color[2]})"

    def line(color: str, height: int = 3) -> str:
        style = f"display:inline-block;width:18px;height:{height}px;background:{color};vertical-align:middle"
        return f'<span style="{style}"></span>'

    def dot(color: str) -> str:
        return f'<span style="display:inline-block;width:9px;height:9px;border-radius:50%;background:{color}"></span>'

    legs = "".join(f'<span style="color:{css(tuple(int(c) for c in LEG_COLORS[i]))}">{i + 1}</span>' for i in range(6))
    rows = [
        (f"<b>→</b> {legs}", "foot forces, legs 1–6"),
        (line(css(POLYGON_COLOR)), "support polygon"),
        (line(css(EDGE_COLOR), 5), "least-stable edge"),
        (line(css(TIPPING_COLOR), 5), "polygon of a step that tips"),
        (dot(css(COM_COLOR)), "centre of mass, on the ground"),
        (dot(css(ZMP_COLOR)), "ZMP the motion needs"),
        (
            line(
                "linear-gradient(90deg," + ",".join(css(tuple(int(c) for c in LEG_COLORS[i])) for i in range(6)) + ")",
                2,
            ),
            "foot trajectories",
        ),
    ]
    body = "".join(
        f'<tr><td style="padding:1px 6px 1px 0;white-space:nowrap">{key}</td><td>{text}</td></tr>' for key, text in rows
    )
    return f'<table style="font-size:11px;line-height:1.2">{body}</table>'


def _rgb(color: np.ndarray) -> tuple[int, int, int]:
    """A colour as viser's ``(r, g, b)``, integers 0..255."""
    r, g, b = (int(c) for c in color)
    return r, g, b


def _mesh(
    scene: viser.SceneApi, name: str, mesh: trimesh.Trimesh, color: tuple[int, int, int], opacity: float | None = None
) -> viser.MeshHandle:
    return scene.add_mesh_simple(
        name,
        np.asarray(mesh.vertices, np.float32),
        np.asarray(mesh.faces, np.uint32),
        color=color,
        flat_shading=False,
        material="standard",
        opacity=opacity,
        cast_shadow=True,
        receive_shadow=True,
    )


def _sky(height: int = 256) -> np.ndarray:
    """A soft vertical gradient for the background (light blue-grey at the top to white)."""
    t = np.linspace(0.0, 1.0, height)[:, None, None]
    top, bottom = np.array([196, 210, 226]), np.array([250, 251, 252])
    column = (top * (1 - t) + bottom * t).astype(np.uint8)
    return np.repeat(column, 4, axis=1)


def _surface_grid(
    terrain: object, bounds: tuple[float, float, float, float], spacing: float = 0.1, sample: float = 0.02
) -> np.ndarray:
    """Line segments of a grid drawn on the terrain surface (lines of constant x and y in G)."""
    x0, x1, y0, y1 = bounds
    segs = []
    for along_x in (False, True):
        fixed = np.arange(x0 if not along_x else y0, (x1 if not along_x else y1) + 1e-9, spacing)
        run = np.arange(y0 if not along_x else x0, (y1 if not along_x else x1) + 1e-9, sample)
        a, b = np.meshgrid(fixed, run, indexing="ij")
        x, y = (b, a) if along_x else (a, b)
        z = terrain.height(x, y) + GROUND_LIFT / 2  # type: ignore[attr-defined]
        pts = np.stack([x, y, z], axis=-1)  # (lines, samples, 3) in G
        segs.append(np.stack([pts[:, :-1], pts[:, 1:]], axis=2).reshape(-1, 2, 3))
    g = np.concatenate(segs)
    return terrain.to_world(g).astype(np.float32)  # type: ignore[attr-defined]


def _pyramids(view: RunView, k: int, force_scale: float) -> np.ndarray:
    """Friction pyramids (4 side edges + 4 base edges per foot) on the contact normal; swing: collapsed."""
    mu = view.plan.terrain.mu
    out = np.zeros((6, 8, 2, 3))
    for i in range(6):
        foot = view.feet[k, i]
        out[i] = foot
        if not view.contact[k, i]:
            continue
        n = view.normals[k, i]
        t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        height = 0.06
        if view.forces is not None:
            height = max(float(view.forces[k, i] @ n) * force_scale, 0.01)
        corners = [foot + height * (n + mu * (sx * t1 + sy * t2)) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
        for c in range(4):
            out[i, c] = (foot, corners[c])
            out[i, 4 + c] = (corners[c], corners[(c + 1) % 4])
    return out.reshape(48, 2, 3)
