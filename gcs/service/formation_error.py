"""Each follower's formation error as the view shows it: how far it is from its slot next to its
team leader, in metres, ``|p_i − p_L − (c_i − c_L)|`` with the epoch's ENU slot offsets ``c``.

One function for a live sample (3-vectors) and a replay (arrays of samples): numpy broadcasts.
Leaders have no error here (their reference is the planned path, not a neighbour).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def formation_errors(positions_m: Mapping[int, np.ndarray], epoch: Mapping) -> dict[int, np.ndarray]:
    """The followers' errors (m) against the epoch's slots.

    Args:
        positions_m: each vehicle's ENU position, shape (3,) or (K, 3) on a common time axis.
        epoch: an ``epochs.jsonl`` record (or :func:`gcs.service.scene.epoch_summary`): its
            ``team_of``, ``leader_of_team`` and ``offsets_enu_m`` keyed by system id as text.

    Returns:
        The error of every follower whose leader's position is known, shape () or (K,).
    """
    team_of, leaders, offsets = epoch["team_of"], epoch["leader_of_team"], epoch["offsets_enu_m"]
    followers, leads = [], []
    for sysid in positions_m:
        key = str(sysid)
        if key not in team_of or key not in offsets:
            continue
        leader = int(leaders[str(team_of[key])])
        if leader != sysid and leader in positions_m:
            followers.append(sysid)
            leads.append(leader)
    if not followers:
        return {}
    # All followers at once (one numpy expression, not one per vehicle: 128 vehicles a live frame).
    follower_m = np.asarray([positions_m[s] for s in followers], dtype=float)  # (M, 3) or (M, K, 3)
    leader_m = np.asarray([positions_m[s] for s in leads], dtype=float)
    slots = np.asarray([offsets[str(s)] for s in followers], dtype=float) - np.asarray(
        [offsets[str(s)] for s in leads], dtype=float
    )
    slots = slots.reshape(slots.shape[:1] + (1,) * (follower_m.ndim - 2) + (3,))
    norms = np.linalg.norm(follower_m - leader_m - slots, axis=-1)
    return dict(zip(followers, norms, strict=True))
