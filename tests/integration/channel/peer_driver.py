"""A NeighbourChannel in its own process, driven by JSON lines on stdin, answering on stdout.

Run as ``python peer_driver.py '<json options>'``; options are ``swarm``, ``sysid``, ``neighbours``
and the :class:`gcs.agents.neighbours.ChannelConfig` fields. It prints ``{"ready": ...}`` once the
channel is open, then one JSON answer per command:

* ``{"op": "publish", "t_us": T}``: publish a state of step T (position encodes sysid and T);
* ``{"op": "wait_step", "t_us": T, "timeout_s": S}``: ``{"ok": [ids]}`` or ``{"missing": [ids]}``;
* ``{"op": "wait_presence", "ids": [...], "timeout_s": S}``: ``{"absent": [ids]}``;
* ``{"op": "peers"}``: the zenoh ids this session is directly connected to, and its own;
* ``{"op": "quit"}``: close and exit.
"""

from __future__ import annotations

import json
import sys

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel, StepTimeoutError
from protocols.codec import NeighbourState, Role


def state_for(sysid: int, t_us: int, seq: int) -> NeighbourState:
    """The state a test peer publishes for step ``t_us``: checkable values derived from its inputs."""
    return NeighbourState(
        seq=seq,
        t_us=t_us,
        sysid=sysid,
        pos_enu_m=(float(sysid), t_us * 1e-6, 10.0),
        vel_enu_mps=(0.5, -0.5, 0.0),
        acc_enu_mps2=(0.0, 0.0, 0.1),
        euler_rad=(0.01, -0.02, 1.5),
        thrust_n=2.55,
        role=Role.FOLLOWER,
        team=0,
        formation_epoch=0,
    )


def main() -> int:
    """Serve commands until ``quit`` or the end of stdin."""
    options = json.loads(sys.argv[1])
    swarm, sysid, neighbours = options.pop("swarm"), options.pop("sysid"), options.pop("neighbours")
    channel = NeighbourChannel(swarm, sysid, neighbours, ChannelConfig(**options))
    print(json.dumps({"ready": sysid, "zid": channel.zid}), flush=True)
    for line in sys.stdin:
        command = json.loads(line)
        op = command["op"]
        if op == "publish":
            channel.publish_state(state_for(sysid, command["t_us"], channel.next_seq()))
            answer: dict[str, object] = {"published": command["t_us"]}
        elif op == "wait_step":
            try:
                states = channel.wait_for_step(command["t_us"], command["timeout_s"])
                answer = {"ok": sorted(states), "pos": {str(k): s.pos_enu_m for k, s in states.items()}}
            except StepTimeoutError as error:
                answer = {"missing": sorted(error.missing)}
        elif op == "wait_presence":
            answer = {"absent": sorted(channel.wait_for_presence(command["ids"], command["timeout_s"]))}
        elif op == "peers":
            answer = {"peers": channel.peers(), "zid": channel.zid}
        elif op == "quit":
            break
        else:
            answer = {"error": f"unknown op {op}"}
        print(json.dumps(answer), flush=True)
    channel.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
