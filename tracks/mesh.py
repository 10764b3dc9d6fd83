"""The road mesh: ribbons for the road, the verges and the lane markings.

Each part is a triangle strip following the centreline, as vertex, face, normal and
colour arrays ready for a viewer, lifted by the centreline's elevation and tilted by its
banking where it has them (the physics collides with a plane for flat tracks, with the
road and verge strips where there are heights).
Consecutive stations share vertices, so a strip is watertight along its length (a closed
loop joins its last station to its first); triangles wind counter-clockwise seen from
above, so their normals point up. On the inside of a corner an offset d is clamped to
0.9/|κ|, where the ribbon would otherwise fold over itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d

from .centreline import Centreline

ROAD_COLOUR = (64, 66, 70)
VERGE_COLOUR = (72, 120, 58)
MARKING_COLOUR = (235, 235, 230)
_FOLD_LIMIT = 0.9


@dataclass(frozen=True, eq=False)
class MeshPart:
    """Triangle mesh: ``vertices`` (N, 3) float32, ``faces`` (M, 3) uint32,
    ``normals`` (N, 3) float32, ``colors`` (N, 3) uint8."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    colors: np.ndarray


@dataclass(frozen=True, eq=False)
class RoadMesh:
    road: MeshPart
    verge: MeshPart
    markings: MeshPart

    @property
    def parts(self) -> tuple[MeshPart, ...]:
        return (self.road, self.verge, self.markings)


def _stations(track: Centreline, station_spacing: float) -> np.ndarray:
    step = max(int(round(station_spacing / track.spacing)), 1)
    idx = np.arange(0, track.size, step)
    if not track.closed and idx[-1] != track.size - 1:
        idx = np.append(idx, track.size - 1)
    return idx


def _inside_curvature(track: Centreline, idx: np.ndarray, side: float, reach: float
                      ) -> np.ndarray:
    """The largest curvature towards ``side`` (+1 left, −1 right) within ``reach`` metres of
    each station: a ribbon edge can fold against any nearby part of the inside."""
    kappa = np.maximum(side * track.curvature, 0.0)
    size = 2 * int(np.ceil(reach / track.spacing)) + 1
    kappa = maximum_filter1d(kappa, size, mode="wrap" if track.closed else "nearest")
    return kappa[idx]


def _clamp_offset(d: np.ndarray, kappa_inside: np.ndarray) -> np.ndarray:
    """Compress |d| smoothly towards 0.9/κ on the inside of corners.

    Offsets below half the limit are exact; above, a tanh keeps them strictly increasing
    (so a ribbon never collapses to zero width) and below the limit (so it never folds).
    """
    limit = _FOLD_LIMIT / np.maximum(kappa_inside, 1e-12)
    knee = 0.5 * limit
    mag = np.abs(d)
    soft = knee + (limit - knee) * np.tanh((mag - knee) / (limit - knee))
    return np.sign(d) * np.where(mag > knee, soft, mag)


def ribbon(track: Centreline, idx: np.ndarray, right: np.ndarray, left: np.ndarray, z: float,
           colour: tuple[int, int, int], name: str, keep: np.ndarray | None = None) -> MeshPart:
    """A strip between signed offsets ``right`` < ``left`` (m, positive left) at the
    stations ``idx``; ``keep`` selects which station-to-station quads are emitted."""
    cx, cy = track.x[idx], track.y[idx]
    nx, ny = -np.sin(track.heading[idx]), np.cos(track.heading[idx])
    reach = float(max(np.abs(right).max(), np.abs(left).max()))

    def clamp(d: np.ndarray) -> np.ndarray:
        left_side = np.where(d > 0, _inside_curvature(track, idx, 1.0, reach), 0.0)
        right_side = np.where(d < 0, _inside_curvature(track, idx, -1.0, reach), 0.0)
        return _clamp_offset(d, left_side + right_side)

    d_right, d_left = clamp(right), clamp(left)
    n = len(idx)
    # A banked road (β, + falling to the right) tilts about the centreline: an offset d
    # across its surface lies d·cos β out and d·sin β up; the elevation lifts it all.
    elevation = track.elevation[idx] if track.elevation is not None else np.zeros(n)
    bank = track.bank[idx] if track.bank is not None else np.zeros(n)
    cos_b, sin_b = np.cos(bank), np.sin(bank)
    vertices = np.empty((2 * n, 3))
    vertices[0::2, 0] = cx + d_right * cos_b * nx
    vertices[0::2, 1] = cy + d_right * cos_b * ny
    vertices[1::2, 0] = cx + d_left * cos_b * nx
    vertices[1::2, 1] = cy + d_left * cos_b * ny
    vertices[0::2, 2] = elevation + d_right * sin_b + z
    vertices[1::2, 2] = elevation + d_left * sin_b + z
    k = np.arange(n if track.closed else n - 1)
    if keep is not None:
        k = k[keep[k]]
    r0, l0 = 2 * k, 2 * k + 1
    r1, l1 = (2 * (k + 1)) % (2 * n), (2 * (k + 1) + 1) % (2 * n)
    faces = np.concatenate([np.stack([r0, r1, l0], 1), np.stack([l0, r1, l1], 1)])
    # the surface normal: up, tilted by the bank towards the lower side
    station_normal = np.stack([-sin_b * nx, -sin_b * ny, cos_b], axis=1)
    normals = np.repeat(station_normal, 2, axis=0).astype(np.float32)
    colors = np.tile(np.array(colour, dtype=np.uint8), (2 * n, 1))
    return MeshPart(name, vertices.astype(np.float32), faces.astype(np.uint32), normals, colors)


def _merge(name: str, parts: list[MeshPart]) -> MeshPart:
    offset, faces = 0, []
    for part in parts:
        faces.append(part.faces + offset)
        offset += len(part.vertices)
    return MeshPart(
        name,
        np.concatenate([p.vertices for p in parts]),
        np.concatenate(faces).astype(np.uint32),
        np.concatenate([p.normals for p in parts]),
        np.concatenate([p.colors for p in parts]),
    )


def road_mesh(track: Centreline, station_spacing: float = 2.0, line_width: float = 0.15,
              dash: float = 3.0, gap: float = 6.0) -> RoadMesh:
    """Mesh the road of ``track``: road, verges both sides, edge lines and a dashed centre
    line (``dash`` on, ``gap`` off, metres)."""
    idx = _stations(track, station_spacing)
    wl, wr = track.width_left[idx], track.width_right[idx]
    verge = np.full(len(idx), track.verge)
    road = ribbon(track, idx, -wr, wl, 0.0, ROAD_COLOUR, "road")
    verges = _merge("verge", [
        ribbon(track, idx, wl, wl + verge, -0.005, VERGE_COLOUR, "verge_left"),
        ribbon(track, idx, -wr - verge, -wr, -0.005, VERGE_COLOUR, "verge_right"),
    ])
    inset = 0.3  # edge lines sit just inside the road edge
    half = line_width / 2
    s = track.s[idx]
    dashed = np.mod(s, dash + gap) < dash
    markings = _merge("markings", [
        ribbon(track, idx, wl - inset - half, wl - inset + half, 0.005, MARKING_COLOUR, "edge_l"),
        ribbon(track, idx, -wr + inset - half, -wr + inset + half, 0.005, MARKING_COLOUR,
               "edge_r"),
        ribbon(track, idx, np.full(len(idx), -half), np.full(len(idx), half), 0.005,
               MARKING_COLOUR, "centre", keep=dashed),
    ])
    return RoadMesh(road, verges, markings)


def triangle_areas(part: MeshPart) -> np.ndarray:
    """Signed areas of the faces seen from above (positive: counter-clockwise, normal up)."""
    a, b, c = (part.vertices[part.faces[:, k]].astype(float) for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
