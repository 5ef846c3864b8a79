"""The 24 leg parts of a robot in a tab's scene, as eight batched meshes.

Legs on one side share their coxa, femur, tibia and footpad meshes (:func:`hexlab.meshes.leg_meshes`),
so each (side, part) is one viser batched mesh of three instances under the floating-base frame.
A playback frame then assigns 16 arrays (positions and orientations of the eight batches) instead of
48 poses of 24 frames, and the browser draws eight instanced meshes instead of 24.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh
import viser
from numpy.typing import NDArray

from hexlab.robot import SIDE_SIGN
from server.lab.run import LINK_PARTS

Rgb = tuple[int, int, int]


class LegParts:
    """Eight batched meshes (left/right × coxa, femur, tibia, footpad) under ``parent``.

    Args:
        scene: the tab's scene.
        parent: the floating-base frame's name (e.g. ``/robot/base``); the batches are its
            children ``{parent}/{side}_{part}``, posed in the body frame L0.
        meshes: ``{side: {part: mesh}}`` of :func:`hexlab.meshes.leg_meshes`, each in its link frame (m).
        color: the colour of part ``part`` of leg ``leg`` (0..5).
        opacity: the meshes' opacity (``None``: opaque).
        shadows: whether the meshes cast and receive shadows.
    """

    def __init__(
        self,
        scene: viser.SceneApi,
        parent: str,
        meshes: dict[str, dict[str, trimesh.Trimesh]],
        color: Callable[[int, str], Rgb],
        opacity: float | None = None,
        shadows: bool = True,
    ) -> None:
        self._batches: list[tuple[viser.BatchedMeshHandle, NDArray[np.intp]]] = []
        for side in ("left", "right"):
            legs = [i for i in range(6) if (SIDE_SIGN[i] > 0) == (side == "right")]
            for p, part in enumerate(LINK_PARTS):
                mesh = meshes[side][part]
                rows = np.array([4 * i + p for i in legs], dtype=np.intp)  # rows of the (24, ·) leg-major poses
                handle = scene.add_batched_meshes_simple(
                    f"{parent}/{side}_{part}",
                    np.asarray(mesh.vertices, np.float32),
                    np.asarray(mesh.faces, np.uint32),
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(legs), 1)),
                    batched_positions=np.zeros((len(legs), 3)),
                    batched_colors=np.array([color(i, part) for i in legs], dtype=np.uint8),
                    lod="off",
                    opacity=opacity,
                    material="standard",
                    flat_shading=False,
                    cast_shadow=shadows,
                    receive_shadow=shadows,
                )
                self._batches.append((handle, rows))

    @property
    def batches(self) -> dict[str, viser.BatchedMeshHandle]:
        """The eight batched meshes by scene name (``{parent}/{side}_{part}``)."""
        return {handle.name: handle for handle, _ in self._batches}

    def pose(self, positions: NDArray[np.float64], wxyzs: NDArray[np.float64]) -> None:
        """Pose the 24 parts: ``positions`` (24, 3) in m and ``wxyzs`` (24, 4) unit quaternions,
        in L0, rows leg-major (leg 1 coxa, femur, tibia, footpad, leg 2 …)."""
        pos, rot = positions.astype(np.float32), wxyzs.astype(np.float32)
        for handle, rows in self._batches:
            handle.batched_positions = pos[rows]
            handle.batched_wxyzs = rot[rows]
