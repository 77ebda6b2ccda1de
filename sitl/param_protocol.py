"""The MAVLink parameter protocol over the Fleet's parameters (all values are REAL32).

PARAM_REQUEST_LIST sends every parameter, PARAM_REQUEST_READ one (by name, or by index when the
index is not −1), PARAM_SET sets one and answers with its new value. The index of a parameter is
its position in ``Fleet.param_names()``. As the protocol has no error reply, a request for an
unknown parameter gets no PARAM_VALUE; a refused PARAM_SET is answered with the unchanged value and
a STATUSTEXT saying why. Both are counted in ``EndpointCounters.rejected_params``.

The simulated fleet is one airframe model (one ``SimParams``, vectorised over the vehicles), so a
parameter set on one vehicle would change them all: ``PARAM_SET VEH_MASS_KG`` from any client
once reconfigured every vehicle of a run. In a fleet of more than one vehicle, PARAM_SET is
therefore refused (every parameter can be read); a lone vehicle's parameters may be set, within
the physical ranges of :mod:`sitl.core.params`.
"""

from __future__ import annotations

from typing import Any

from protocols.mavlink_dialect import mavlink
from sitl.vehicle_context import VehicleContext


class ParamProtocol:
    """Answers one vehicle's parameter requests.

    Args:
        endpoint: the vehicle's endpoint (its fleet, which holds the parameters, counters and
            send queue).
    """

    def __init__(self, endpoint: VehicleContext) -> None:
        self._fleet = endpoint.fleet
        self._endpoint = endpoint

    def on_request_list(self, _message: Any) -> None:
        """PARAM_REQUEST_LIST: every parameter, in index order."""
        names = self._fleet.param_names()
        for index, name in enumerate(names):
            self._send_value(name, index, len(names))

    def on_request_read(self, message: Any) -> None:
        """PARAM_REQUEST_READ: one parameter by index (``param_index >= 0``) or by name."""
        names = self._fleet.param_names()
        index = int(message.param_index)
        if index >= 0:
            if index >= len(names):
                self._endpoint.counters.rejected_params += 1
                return
            self._send_value(names[index], index, len(names))
            return
        name = _name(message.param_id)
        if name not in names:
            self._endpoint.counters.rejected_params += 1
            return
        self._send_value(name, names.index(name), len(names))

    def on_set(self, message: Any) -> None:
        """PARAM_SET: set a parameter and answer with the value it now has."""
        names = self._fleet.param_names()
        name = _name(message.param_id)
        try:
            if self._fleet.count > 1:
                raise ValueError(f"{name[:16]} is shared by {self._fleet.count} vehicles: read-only")
            self._fleet.set_param(name, float(message.param_value))
        except ValueError as error:
            self._endpoint.counters.rejected_params += 1
            self._endpoint.announce(mavlink.MAV_SEVERITY_WARNING, str(error))
            if name not in names:
                return
        self._send_value(name, names.index(name), len(names))

    def _send_value(self, name: str, index: int, count: int) -> None:
        self._endpoint.send(
            mavlink.MAVLink_param_value_message(
                name.encode("ascii"),
                self._fleet.get_param(name),
                mavlink.MAV_PARAM_TYPE_REAL32,
                count,
                index,
            )
        )


def _name(param_id: str | bytes) -> str:
    """A parameter id as received (pymavlink gives str; be lenient with NUL padding)."""
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return param_id.rstrip("\x00")
