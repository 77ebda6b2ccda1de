"""Hosts on one machine: Linux network namespaces joined by a switch, with loss, delay and partitions.

Each host ``i`` (1-based) is a namespace with two links to the rest of the machine:

* ``net0``, a port of a bridge shared by every host: the network the agents' zenoh sessions
  cross, at ``10.77.0.(10+i)/24``; the root namespace, where the supervisor runs, is a port of it
  too, at ``10.77.0.1`` (a veth link). The bridge lives in a namespace of its own (the switch):
  bridged frames then meet only that namespace's (empty) firewall, not the machine's (a Docker
  host's FORWARD policy is DROP, and ``bridge-nf-call-iptables`` hands bridged frames to it).
  A host's ``net0`` and its switch port ``h<i>`` are the two ends of a veth link, or, in a lab
  made ``delayed``, two TAP devices joined by one :mod:`~tests.integration.netns.delay_link`
  process for the whole lab, which delays what the host sends;
* ``radio0``, a veth link point to point to ``10.78.i.1``: the vehicle link to the simulator, kept
  clean, as an agent's own radio to its own vehicle would be, so that the figures measure the
  network between agents and not a slower autopilot link.

The hosts have no default route, so two hosts meet only over the bridge. Faults (:class:`Shape`),
all on what each host sends (to another host or to the supervisor), so that every one-way path
from an agent's host meets them once; the supervisor's own sending is not shaped:

* **loss**: an nftables table of the ``bridge`` family in the switch drops at random that share
  of the IP frames a host sends;
* **delay and jitter** (``delayed`` labs): the delay link holds each frame a host sends for the
  delay ± a uniform jitter, in order (netem is not in the kernel this was built on: see the delay
  link's docstring for why user space, and what that costs);
* **partition** (:meth:`Lab.partition`): the nftables table drops everything to and from chosen
  hosts.

Everything needs root, iproute2, nftables and ``/dev/net/tun``; :func:`unavailable` says why not,
for a skip. The machine's own namespace gets one veth end per host for its radio and one for the
supervisor on the network, nothing else: no rule, no bridge.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tests.integration.netns.delay_link import LinkDelay

NETWORK = "10.77.0"
SUPERVISOR_ADDRESS = f"{NETWORK}.1"
_CLEANUP_TIMEOUT_S = 10.0
_DELAY_LINK = Path(__file__).with_name("delay_link.py")
_PROBE = Path(__file__).with_name("udp_probe.py")
_PROBE_PORT = "47999"
# Every lab takes the same addresses in the machine's namespace, so two at once (two checkouts'
# test runs) would break each other: a lab waits for this lock, held while it exists.
_LOCK_PATH = Path("/run/swarm-gcs-netns-lab.lock")


def _run(*command: str, namespace: str | None = None, stdin: str | None = None) -> None:
    prefix = ["ip", "netns", "exec", namespace] if namespace else []
    full = [*prefix, *command]
    done = subprocess.run(full, input=stdin, capture_output=True, text=True, check=False, timeout=30)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(full)}: {done.stderr.strip()}")


def unavailable() -> str | None:
    """Why this machine cannot host a lab (not root; no iproute2, nftables or namespaces), or None."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if not os.path.exists("/dev/net/tun"):
        return "needs /dev/net/tun (TAP devices) for the hosts' links"
    for tool in ("ip", "nft"):
        if shutil.which(tool) is None:
            return f"needs {tool} (iproute2, nftables)"
    probe = f"sgprobe{os.getpid() % 100000}"
    try:
        _run("ip", "netns", "add", probe)
        try:
            _run("ip", "link", "add", "p0", "type", "veth", "peer", "name", "p1", namespace=probe)
            _run("nft", "-f", "-", namespace=probe, stdin=_table("probe", [], 0, set()))
        finally:
            _run("ip", "netns", "del", probe)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as error:
        return f"cannot create namespaces, veth links and nftables rules here: {error}"
    return None


@dataclass(frozen=True)
class Shape:
    """Faults on what each host sends: delay and jitter (ms, the delay link: uniform ±jitter, in
    order), loss (percent, nftables)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss_pct: float = 0.0


def _table(name: str, ports: list[str], loss_permille: int, cut: set[str]) -> str:
    """An nftables script that (re)creates the switch's bridge table atomically: every frame
    between two ports is forwarded, so one chain sees them all."""
    rules: list[str] = []
    for port in ports:
        if port in cut:
            rules += [f'iifname "{port}" drop', f'oifname "{port}" drop']
        elif loss_permille > 0:
            rules.append(f'iifname "{port}" ether type ip numgen random mod 1000 < {loss_permille} drop')
    body = "".join(f"    {rule}\n" for rule in rules)
    return (
        f"table bridge {name} {{}}\ndelete table bridge {name}\n"
        f"table bridge {name} {{\n  chain forward {{\n"
        f"    type filter hook forward priority 0; policy accept;\n{body}  }}\n}}\n"
    )


def _link_exists(name: str) -> bool:
    return subprocess.run(["ip", "link", "show", name], capture_output=True, check=False).returncode == 0


class Lab:
    """``hosts`` namespaces named ``<tag>h<i>`` (see the module docstring); a context manager.

    ``delayed``: the hosts' links are the TAP pairs of the delay link, which can delay; otherwise
    veth pairs, kernel only (delays refused), so that the figures without delay owe nothing to a
    user-space process the machine's load can hold up.
    """

    def __init__(self, hosts: int, tag: str = "sg", *, delayed: bool = False) -> None:
        self.tag = tag
        self.hosts = hosts
        self.delayed = delayed
        self.switch = f"{tag}sw"
        self.uplink = f"{tag}sup"  # the supervisor's end, in the root namespace
        self.table = "lab"
        self._shape = Shape()
        self._cut: set[int] = set()
        self._link: subprocess.Popen[str] | None = None
        self._lock: int | None = None

    def namespace(self, host: int) -> str:
        return f"{self.tag}h{host}"

    def address(self, host: int) -> str:
        """The host's address on the agents' network."""
        return f"{NETWORK}.{10 + host}"

    def radio_gateway(self, host: int) -> str:
        """The simulator's address as seen from ``host`` (over its clean vehicle link)."""
        return f"10.78.{host}.1"

    def _port(self, host: int) -> str:
        """The switch's port of ``host``."""
        return f"h{host}"

    def __enter__(self) -> Lab:
        self._lock = os.open(_LOCK_PATH, os.O_RDWR | os.O_CREAT, 0o600)
        fcntl.flock(self._lock, fcntl.LOCK_EX)  # waits for another lab to close
        self._remove()  # what a killed earlier run may have left
        try:
            switch = self.switch
            _run("ip", "netns", "add", switch)
            _run("ip", "link", "add", "br0", "type", "bridge", namespace=switch)
            _run("ip", "link", "set", "br0", "up", namespace=switch)
            _run("ip", "link", "add", self.uplink, "type", "veth", "peer", "name", "sup", "netns", switch)
            _run("ip", "link", "set", "sup", "master", "br0", "up", namespace=switch)
            _run("ip", "addr", "add", f"{SUPERVISOR_ADDRESS}/24", "dev", self.uplink)
            _run("ip", "link", "set", self.uplink, "up")
            for host in range(1, self.hosts + 1):
                ns, port, radio = self.namespace(host), self._port(host), f"{self.tag}r{host}"
                _run("ip", "netns", "add", ns)
                _run("ip", "link", "set", "lo", "up", namespace=ns)
                if self.delayed:
                    _run("ip", "tuntap", "add", "dev", "net0", "mode", "tap", namespace=ns)
                    _run("ip", "tuntap", "add", "dev", port, "mode", "tap", namespace=switch)
                else:
                    veth = (
                        "ip",
                        "link",
                        "add",
                        "net0",
                        "type",
                        "veth",
                        "peer",
                        "name",
                        port,
                        "netns",
                        switch,
                    )
                    _run(*veth, namespace=ns)
                _run("ip", "link", "set", port, "master", "br0", "up", namespace=switch)
                _run("ip", "addr", "add", f"{self.address(host)}/24", "dev", "net0", namespace=ns)
                _run("ip", "link", "set", "net0", "up", namespace=ns)
                _run("ip", "link", "add", radio, "type", "veth", "peer", "name", "radio0", "netns", ns)
                _run("ip", "addr", "add", f"{self.radio_gateway(host)}/30", "dev", radio)
                _run("ip", "link", "set", radio, "up")
                _run("ip", "addr", "add", f"10.78.{host}.2/30", "dev", "radio0", namespace=ns)
                _run("ip", "link", "set", "radio0", "up", namespace=ns)
            if self.delayed:
                self._start_link()
            self._apply()
        except BaseException:
            self.close()
            raise
        return self

    def _start_link(self) -> None:
        """Start the delay link joining every host's two TAP devices; wait for it to attach."""
        links = [f"{self.namespace(h)}:net0:{self.switch}:{self._port(h)}" for h in range(1, self.hosts + 1)]
        self._link = subprocess.Popen(
            [sys.executable, str(_DELAY_LINK), *links],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self._expect_link("ready")

    def _expect_link(self, word: str) -> None:
        assert self._link is not None and self._link.stdout is not None
        line = self._link.stdout.readline().strip()
        if line != word:
            raise RuntimeError(f"the lab's delay link said {line!r}, not {word!r} (exit {self._link.poll()})")

    def shape(self, shape: Shape) -> None:
        """Put ``shape`` on what every host sends (partitions stay).

        Raises:
            ValueError: a delay on a lab made without ``delayed``, or a jitter beyond the delay.
        """
        delay = LinkDelay(shape.delay_ms, shape.jitter_ms)
        if self._link is not None and self._link.stdin is not None:
            self._link.stdin.write(
                json.dumps({"delay_ms": delay.delay_ms, "jitter_ms": delay.jitter_ms}) + "\n"
            )
            self._link.stdin.flush()
            self._expect_link("ok")
        elif delay.delay_ms > 0.0:
            raise ValueError("this lab was made without delayed=True: its links cannot delay")
        self._shape = shape
        self._apply()

    def one_way_s(self, source: int, target: int, count: int, interval_s: float) -> list[tuple[int, float]]:
        """Send ``count`` UDP probes from host ``source`` to host ``target``, one every
        ``interval_s``: the (sequence, one-way seconds) of those that came, in arrival order
        (``udp_probe.py``)."""

        def on(host: int, *command: str) -> list[str]:
            return ["ip", "netns", "exec", self.namespace(host), sys.executable, str(_PROBE), *command]

        receiver = subprocess.Popen(
            on(target, "receive", _PROBE_PORT, str(count), "3"), stdout=subprocess.PIPE, text=True
        )
        assert receiver.stdout is not None
        try:
            if receiver.stdout.readline().strip() != "listening":
                raise RuntimeError(f"the probe receiver on host {target} did not start")
            sender = on(source, "send", self.address(target), _PROBE_PORT, str(count), repr(interval_s))
            subprocess.run(sender, check=True, timeout=60 + count * interval_s)
            return [(seq, one_way) for seq, one_way in json.loads(receiver.stdout.readline())]
        finally:
            receiver.wait(timeout=30)
            receiver.stdout.close()

    def link_drops(self) -> int:
        """Frames the kernel dropped so far on the hosts' links, both ends and ways (on TAP devices:
        a full queue while the delay link was not scheduled, say): loss that nobody asked for."""
        total = 0
        for host in range(1, self.hosts + 1):
            for namespace, device in ((self.namespace(host), "net0"), (self.switch, self._port(host))):
                shown = subprocess.run(
                    ["ip", "netns", "exec", namespace, "ip", "-j", "-s", "link", "show", "dev", device],
                    capture_output=True,
                    text=True,
                    check=True,
                    timeout=30,
                )
                stats = json.loads(shown.stdout)[0]["stats64"]
                total += stats["rx"]["dropped"] + stats["tx"]["dropped"]
        return total

    def partition(self, hosts: set[int]) -> None:
        """Cut ``hosts`` off the network, both ways (every frame on their links dropped); empty heals."""
        self._cut = set(hosts)
        self._apply()

    def _apply(self) -> None:
        ports = [self._port(host) for host in range(1, self.hosts + 1)]
        permille = round(self._shape.loss_pct * 10)
        script = _table(self.table, ports, permille, {self._port(h) for h in self._cut})
        _run("nft", "-f", "-", namespace=self.switch, stdin=script)

    def close(self) -> None:
        """Stop the delay link; delete the namespaces (their links, the bridge and the table go
        with them). Never raises."""
        if self._link is not None:
            for stream in (self._link.stdin, self._link.stdout):
                if stream is not None:
                    with contextlib.suppress(OSError):  # it had ended already
                        stream.close()  # the end of its stdin ends it
            try:
                self._link.wait(timeout=_CLEANUP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._link.kill()
                self._link.wait()
            self._link = None
        self._remove()
        if self._lock is not None:
            os.close(self._lock)  # releases the lock
            self._lock = None

    def _remove(self) -> None:
        for namespace in [self.switch, *(self.namespace(h) for h in range(1, self.hosts + 1))]:
            subprocess.run(["ip", "netns", "del", namespace], capture_output=True, check=False)
        deadline = time.monotonic() + _CLEANUP_TIMEOUT_S  # the kernel removes the links afterwards
        while time.monotonic() < deadline and _link_exists(self.uplink):
            time.sleep(0.05)

    def __exit__(self, *_exc: object) -> None:
        self.close()
