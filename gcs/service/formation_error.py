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
    errors = {}
    for sysid, position in positions_m.items():
        key = str(sysid)
        if key not in team_of or key not in offsets:
            continue
        leader = int(leaders[str(team_of[key])])
        if leader == sysid or leader not in positions_m:
            continue
        slot = np.asarray(offsets[key]) - np.asarray(offsets[str(leader)])
        errors[sysid] = np.linalg.norm(np.asarray(position) - np.asarray(positions_m[leader]) - slot, axis=-1)
    return errors
