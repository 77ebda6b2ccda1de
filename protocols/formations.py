"""Formation generators: slot offsets for n vehicles in a formation frame, for missions and the planner.

The formation frame is x forward, y left, z up, in metres. Slot 0 is the anchor (the leader) at
the origin; the others trail behind it (negative x), which is what a leader–follower formation
flying forward needs. ``heading_rad`` turns the whole pattern about z, so that "forward" points
wherever the mission wants it in its own formation frame (0 = +x, π/2 = +y, counter-clockwise as
the paper's ψ). With the mission's ``rotate_with_heading`` off, the formation frame *is* the ENU
mission frame; with it on, the GCS turns it by the leader's yaw ψ (paper Eq. 25).

Every generator returns an (n, 3) float array, slot k on row k.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
FormationKind = Literal["diamond", "line", "abreast", "v", "grid"]


def rotate_about_z(offsets_m: FloatArray, heading_rad: float) -> FloatArray:
    """Turn (n, 3) offsets counter-clockwise by ``heading_rad`` about the z axis."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(offsets_m, dtype=float) @ turn.T


def _forward_left(pairs: list[tuple[float, float]]) -> FloatArray:
    offsets = np.zeros((len(pairs), 3))
    offsets[:, :2] = pairs
    return offsets


def line(n: int, spacing_m: float) -> FloatArray:
    """Single file (a column): slot k flies k·spacing behind the leader, the paper's linear formation."""
    return _forward_left([(-k * spacing_m, 0.0) for k in range(n)])


def abreast(n: int, spacing_m: float) -> FloatArray:
    """Side by side: slots alternate left and right of the leader, one spacing further out each pair."""
    return _forward_left([(0.0, (1 if k % 2 else -1) * ((k + 1) // 2) * spacing_m) for k in range(n)])


def v(n: int, spacing_m: float) -> FloatArray:
    """A V opening backwards: slot k is rank ⌈k/2⌉ back and out, odd slots left, even slots right."""
    pairs = []
    for k in range(n):
        rank = (k + 1) // 2
        side = 1 if k % 2 else -1
        pairs.append((-rank * spacing_m, side * rank * spacing_m))
    return _forward_left(pairs)


def diamond(n: int, spacing_m: float) -> FloatArray:
    """A square lattice turned 45°, point forward: for 4 vehicles the leader, back-left, back-right, back.

    ``spacing_m`` is the step along and across the track (the side of the diamond is √2 times it),
    as in the paper's S1 offsets (−2, −2), (0, −4), (2, −2) for a spacing of 2 m. Slots are filled
    rank by rank (distance behind the leader), left to right within a rank.
    """
    side = max(1, math.ceil(math.sqrt(n)))
    cells = [(i, j) for i in range(side) for j in range(side)]
    cells.sort(key=lambda cell: (cell[0] + cell[1], cell[1] - cell[0]))
    return _forward_left([(-(i + j) * spacing_m, (i - j) * spacing_m) for i, j in cells[:n]])


def grid(n: int, spacing_m: float, columns: int | None = None) -> FloatArray:
    """Rows of ``columns`` (default ⌈√n⌉) vehicles, the leader at the front-left corner.

    Slot k is in row k // columns (counted backwards) and column k % columns (counted to the right).
    """
    width = columns or max(1, math.ceil(math.sqrt(n)))
    return _forward_left([(-(k // width) * spacing_m, -(k % width) * spacing_m) for k in range(n)])


_SIMPLE: dict[str, Callable[[int, float], FloatArray]] = {
    "diamond": diamond,
    "line": line,
    "abreast": abreast,
    "v": v,
}


def generate(
    kind: FormationKind, n: int, spacing_m: float, heading_rad: float = 0.0, columns: int | None = None
) -> FloatArray:
    """Offsets (n, 3) of formation ``kind`` with ``spacing_m``, facing ``heading_rad`` in its frame.

    Args:
        kind: one of "diamond", "line" (single file), "abreast", "v", "grid".
        n: number of slots, at least 1.
        spacing_m: step between neighbouring slots, metres, positive.
        heading_rad: direction of "forward" in the formation frame (0 = +x, counter-clockwise).
        columns: vehicles per row, for "grid" only.

    Raises:
        ValueError: unknown kind, n < 1, a non-positive spacing, or columns given for a non-grid.
    """
    if n < 1:
        raise ValueError(f"a formation needs at least one vehicle, got {n}")
    if not spacing_m > 0.0:
        raise ValueError(f"spacing must be positive, got {spacing_m}")
    if kind == "grid":
        offsets = grid(n, spacing_m, columns)
    elif columns is not None:
        raise ValueError(f"columns applies to grid formations only, not {kind!r}")
    elif kind in _SIMPLE:
        offsets = _SIMPLE[kind](n, spacing_m)
    else:
        raise ValueError(f"unknown formation kind {kind!r}")
    # Rounded to the nanometre so that a quarter turn gives 0.0, not 6e-16; slot 0 stays the origin.
    return np.round(rotate_about_z(offsets, heading_rad), 9) + 0.0
