"""The live feed of a run: every vehicle's state as the supervisor's observer channel sees it, sampled
at a fixed rate on a thread of its own and handed, as one JSON text per frame, to whoever follows.

The supervisor's channel already holds every vehicle's newest state (its 50 Hz publications); a
frame reads them all once, adds what the view needs (phase, epoch, formation errors, link health,
mode and armed bit, events) and is encoded once for every follower, so followers cost the service
a callback each, not a sampling each. A follower that cannot keep up drops frames (its queue keeps
only the newest, :mod:`gcs.service.api`), never delays the others or the flight.

Frame (``type: "frame"``), all positions ENU metres in the mission frame:

* ``seq``, ``wall_s`` (the service's ``time.time()`` at sampling: a follower on the same clock
  measures its lag), ``status`` (the run's), ``t_s`` (simulated seconds since the take-off step;
  negative before), ``phase`` (``preflight``, ``takeoff``, ``cruise``, ``hold``, ``land``, ``done``),
  ``epoch`` (the formation epoch in force: teams, leaders, ENU slot offsets),
* ``vehicles``: per vehicle ``sysid``, ``pos_m``, ``yaw_rad`` (ENU, 0 faces east), ``armed``,
  ``mode``, ``link`` (``ok``, ``stale``: nothing for 0.5 s, ``lost``: longer than the mission's
  link-loss timeout or the agent says so, ``ended``: its agent is done), ``age_s``, ``team``,
  ``leader``, ``error_m`` (:mod:`gcs.service.formation_error`; None for leaders), ``flags``,
  ``outcome`` (once its agent ended),
* ``events``: the run's switch, phase, fault and failure events so far (the newest 200),
* ``sample_cpu_ms``: the CPU time the previous frame cost the service (sampling, encoding, handing
  to followers), a measure of what the live view adds.
"""

from __future__ import annotations

import functools
import json
import threading
import time
from collections.abc import Callable
from typing import Any

from gcs.run.supervisor import Supervisor
from gcs.service.formation_error import formation_errors
from gcs.service.link_watch import LinkWatch
from gcs.service.timeline_view import TimelineView
from protocols.codec import StateFlags

STALE_S = 0.5  # nothing from a vehicle for this long marks its link stale
_MAX_EVENTS = 200
# The flags as plain ints: IntFlag arithmetic costs microseconds an operation (128 vehicles a frame).
_FAULT_FLAGS = int(StateFlags.FAILSAFE | StateFlags.LINK_LOST | StateFlags.CRASHED)
_LINK_LOST, _ARMED, _OFFBOARD = int(StateFlags.LINK_LOST), int(StateFlags.ARMED), int(StateFlags.OFFBOARD)
_EPOCH_KEYS = ("epoch", "formation", "time_us", "team_of", "leader_of_team", "offsets_enu_m", "cause")

Follower = Callable[[str, bool], None]  # a frame's JSON text, and whether it is the last


@functools.cache
def _flag_names(flags: int) -> tuple[str, ...]:
    """The names of the flags set in ``flags`` (once per value: enum arithmetic is slow, and a
    frame of 128 vehicles asked it 128 times)."""
    return tuple(f.name for f in StateFlags if f and f & flags and f.name is not None)


class LiveFeed:
    """Frames of one run (module docstring), ``rate_hz`` of them a second while it flies.

    Args:
        run_id: the run's name, carried in every frame.
        supervisor: the run (its :attr:`~gcs.run.supervisor.Supervisor.channel` once it flies).
        scene: its :func:`gcs.service.scene.mission_scene`.
        link_watch: the tap on the vehicles' links (None when the agents run in other processes:
            mode and armed bit then come from the agents' state flags).
        rate_hz: frames a second.
    """

    def __init__(
        self,
        run_id: str,
        supervisor: Supervisor,
        scene: dict,
        link_watch: LinkWatch | None,
        rate_hz: float = 20.0,
    ) -> None:
        self.run_id = run_id
        self.supervisor = supervisor
        self.scene = scene
        self.link_watch = link_watch
        self.period_s = 1.0 / rate_hz
        self.status = "starting"
        self._timeline = TimelineView(supervisor.out_dir)
        self._lock = threading.Lock()
        self._followers: list[Follower] = []
        self._events: list[dict] = []
        self._seen_epochs: set[int] = set()
        self._seen_phases: set[tuple[str, int]] = set()
        self._faulty: dict[int, str] = {}
        self._offsets: dict[int, tuple[float, ...]] = {}
        self._seq = 0
        self._frame: dict[str, Any] | None = None
        self._text = ""
        self._final = False
        self._cost_ms: float | None = None
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"live-{run_id}", daemon=True)

    def start(self) -> None:
        """Start sampling."""
        self._thread.start()

    def finish(self, status: str, reasons: list[str]) -> None:
        """The run is over: add its failures as events, send the last frame, stop sampling."""
        self._closed.set()
        if self._thread.is_alive():
            self._thread.join()
        self.status = status
        for reason in reasons:
            self._event("failure", reason)
        self._publish(self._sample(final=True), final=True)

    def latest(self) -> dict[str, Any] | None:
        """The newest frame (None before the first)."""
        with self._lock:
            return self._frame

    def follow(self, follower: Follower) -> Callable[[], None]:
        """Hand every frame's JSON text to ``follower`` (on the sampling thread: it must not block),
        starting with the newest; returns the call that stops it."""
        with self._lock:
            self._followers.append(follower)
            text, final = self._text, self._final
        if text:
            follower(text, final)

        def unfollow() -> None:
            with self._lock:
                if follower in self._followers:
                    self._followers.remove(follower)

        return unfollow

    # --- sampling -------------------------------------------------------------------------------

    def _loop(self) -> None:
        next_s = time.monotonic()
        while not self._closed.is_set():
            begin_s = time.thread_time()
            frame = self._sample(final=False)
            frame["sample_cpu_ms"] = self._cost_ms
            self._publish(frame)
            self._cost_ms = round((time.thread_time() - begin_s) * 1e3, 3)
            next_s = max(next_s + self.period_s, time.monotonic())
            self._closed.wait(max(next_s - time.monotonic(), 0.0))

    def _publish(self, frame: dict[str, Any], final: bool = False) -> None:
        text = json.dumps(frame, separators=(",", ":"))
        with self._lock:
            self._frame, self._text, self._final = frame, text, final
            followers = list(self._followers)
        for follower in followers:
            follower(text, final)

    def _event(self, kind: str, text: str, t_s: float | None = None, sysid: int | None = None) -> None:
        self._events.append({"kind": kind, "t_s": t_s, "sysid": sysid, "text": text})
        del self._events[:-_MAX_EVENTS]

    def _sample(self, *, final: bool) -> dict[str, Any]:
        supervisor = self.supervisor
        channel = supervisor.channel
        states = {}
        if channel is not None:
            for sysid in supervisor.sysids:
                entry = channel.latest(sysid)
                if entry is not None:
                    states[sysid] = entry
        timeline = self._timeline.read()
        sim_us = max((s.t_us for s, _ in states.values()), default=0)
        start_us = timeline.start_us()
        t_s = None if start_us is None or not states else round((sim_us - start_us) / 1e6, 3)
        epoch = timeline.epoch_at(sim_us) or self.scene["epochs"][0]
        self._timeline_events(timeline, sim_us, start_us)
        runner = supervisor.runner
        outcomes = runner.outcomes() if runner is not None else {}
        errors = formation_errors({s: st.pos_enu_m for s, (st, _) in states.items()}, epoch)
        vehicles = [
            self._vehicle(sysid, states[sysid], epoch, errors.get(sysid), outcomes.get(sysid), t_s=t_s)
            for sysid in supervisor.sysids
            if sysid in states
        ]
        phase = "done" if final else (timeline.phase_at(sim_us) if states else None) or "preflight"
        self._seq += 1
        return {
            "type": "frame",
            "run": self.run_id,
            "seq": self._seq,
            "wall_s": time.time(),
            "status": self.status,
            "t_s": t_s,
            "phase": phase,
            "epoch": {k: epoch[k] for k in _EPOCH_KEYS if k in epoch},
            "vehicles": vehicles,
            "events": list(self._events),
        }

    def _timeline_events(self, timeline: Any, sim_us: int, start_us: int | None) -> None:
        def since_start(t_us: int) -> float | None:
            return None if start_us is None else round((t_us - start_us) / 1e6, 3)

        for record in timeline.epochs:
            number = record["epoch"]
            if number > 0 and number not in self._seen_epochs and record["time_us"] <= sim_us:
                self._seen_epochs.add(number)
                text = f"switch to {record['formation']} (epoch {number}): {record.get('cause', '')}"
                self._event("switch", text, since_start(record["time_us"]))
        for name, t_us in timeline.phases:
            if (name, t_us) not in self._seen_phases and t_us <= sim_us:
                self._seen_phases.add((name, t_us))
                self._event("hold" if name == "hold" else "phase", name, since_start(t_us))

    def _placed(
        self,
        sysid: int,
        position: tuple[float, ...],
        *,
        state_age_s: float,
        local: tuple[tuple[float, float, float], float] | None,
    ) -> tuple[float, ...]:
        """The vehicle's mission-frame position: its agent's state while it publishes, else (landing
        after an abort, a silent agent) its own newest LOCAL_POSITION_NED moved by the offset between
        the two measured while both came (a real autopilot's local frame is not the mission's)."""
        if local is None:
            return position
        local_m, _ = local
        if state_age_s <= STALE_S:
            self._offsets[sysid] = tuple(p - q for p, q in zip(position, local_m, strict=True))
            return position
        offset = self._offsets.get(sysid)
        if offset is None:
            return position
        return tuple(q + d for q, d in zip(local_m, offset, strict=True))

    def _vehicle(
        self, sysid: int, entry: tuple, epoch: dict, error: Any, outcome: Any, *, t_s: float | None
    ) -> dict[str, Any]:
        state, age_s = entry
        flags = int(state.flags)
        watched = self.link_watch.status(sysid) if self.link_watch is not None else None
        position = tuple(float(c) for c in state.pos_enu_m)
        if watched is not None:
            age_s = min(age_s, self.link_watch.now_s() - watched.last_message_s)
            position = self._placed(sysid, position, state_age_s=entry[1], local=watched.local_enu_m)
        if outcome is not None:
            link = "ended"
        elif flags & _LINK_LOST or age_s > self.scene["link_loss_timeout_s"]:
            link = "lost"
        else:
            link = "stale" if age_s > STALE_S else "ok"
        fault = [*_flag_names(flags & _FAULT_FLAGS)] + (["link lost"] if link == "lost" else [])
        if fault and sysid not in self._faulty:
            self._faulty[sysid] = ", ".join(fault)
            self._event("fault", f"vehicle {sysid}: {', '.join(fault)}", t_s, sysid)
        elif not fault:
            self._faulty.pop(sysid, None)
        team = epoch["team_of"].get(str(sysid))
        leader = team is not None and int(epoch["leader_of_team"][str(team)]) == sysid
        mode = watched.mode if watched is not None and watched.mode is not None else None
        armed = watched.armed if watched is not None and watched.armed is not None else None
        return {
            "sysid": sysid,
            "pos_m": [round(c, 3) for c in position],
            "yaw_rad": round(float(state.euler_rad[2]), 4),
            "armed": bool(flags & _ARMED) if armed is None else armed,
            "mode": mode or ("GUIDED" if flags & _OFFBOARD else "-"),
            "link": link,
            "age_s": round(float(age_s), 3),
            "team": team,
            "leader": leader,
            "error_m": None if error is None else round(float(error), 4),
            "flags": list(_flag_names(flags)),
            "outcome": None if outcome is None else outcome.status,
        }
