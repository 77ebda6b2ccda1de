"""Attack tests of the neighbour channel's security over real zenoh sessions (issue 12).

Two members' channels (vehicles 1 and 2, each with a session of its own, linked by TLS or
authenticated TCP on loopback) exchange states while an outside zenoh session, configured as an
attacker would configure it (no access-control list of its own), connects to both members'
endpoints, subscribes to the whole swarm, queries its liveliness tokens, and then publishes forged
states, epochs and a liveliness token. Every case runs the same attack with a *member's*
credentials too, and without any security, where the attacker does read and forge: the test can
fail. The certificates are made for each test (``certs.py``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
import zenoh

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel
from gcs.agents.zenoh_security import (
    ChannelSecurity,
    Credentials,
    SessionEndpoints,
    TlsFiles,
    load_secrets,
    mission_security,
    session_endpoints,
)
from gcs.run.supervisor import Supervisor
from protocols import keys
from protocols.codec import FormationEpoch, StandingPosition, encode_epoch, encode_stand, encode_state
from protocols.errors import UserError
from tests.integration.channel.certs import issue, make_authority
from tests.integration.channel.conftest import free_tcp_port
from tests.integration.channel.peer_driver import state_for
from tests.scenarios.conftest import MISSIONS

pytestmark = pytest.mark.integration

WAIT_S = 20.0  # bound on waits for what must happen (a shared machine)
READ_WINDOW_S = 2.0  # members publish this long while the attacker listens
FORGE_WINDOW_S = 2.0  # the attacker forges this long while the members listen
STEP_US = 20_000
MEMBER_CN = "alpha-member"
FORGED_SYSID = 9  # a vehicle that is not in the swarm: its liveliness token is forged
FORGED_EPOCH = 7


@dataclass(frozen=True)
class Pki:
    """Test credentials: the swarm's CA and member certificate, an outsider's certificate from the
    same CA, a stranger's from another CA, and the user dictionary (``alpha`` is a member,
    ``beta`` is known to the dictionary but not a member)."""

    directory: Path
    ca: Path
    member: tuple[Path, Path]
    outsider: tuple[Path, Path]
    stranger_ca: Path
    stranger: tuple[Path, Path]
    dictionary: Path


@pytest.fixture
def pki(tmp_path: Path) -> Pki:
    authority = make_authority(tmp_path)
    other = make_authority(tmp_path, "stranger-ca")
    dictionary = tmp_path / "users.txt"
    dictionary.write_text("alpha:alpha-password\nbeta:beta-password\n")
    return Pki(
        tmp_path,
        authority.cert_path,
        issue(authority, tmp_path, MEMBER_CN),
        issue(authority, tmp_path, "outsider"),
        other.cert_path,
        issue(other, tmp_path, "stranger"),
        dictionary,
    )


def write_secrets(pki: Pki, kind: str, name: str = "secrets.yaml") -> Path:
    """A secrets file of kind ``tls``, ``usrpwd`` or ``both`` for the members (relative paths)."""
    document: dict[str, object] = {"members": {}}
    if kind in ("tls", "both"):
        document["tls"] = {
            "root_ca_certificate": pki.ca.name,
            "certificate": pki.member[0].name,
            "private_key": pki.member[1].name,
        }
        document["members"]["cert_common_names"] = [MEMBER_CN]  # type: ignore[index]
    if kind in ("usrpwd", "both"):
        document["usrpwd"] = {"user": "alpha", "password": "alpha-password", "dictionary_file": "users.txt"}
    path = pki.directory / name
    path.write_text(yaml.safe_dump(document))
    return path


# --- the attacker: a plain zenoh session, as an outsider would open it --------------------------------


def attacker_settings(pki: Pki, attacker: str) -> dict[str, object]:
    """zenoh configuration entries of each attacker (and of the control: a member's credentials)."""
    tls = {"root_ca_certificate": str(pki.ca), "verify_name_on_connect": False}
    if attacker == "member-both":
        return attacker_settings(pki, "member-cert") | attacker_settings(pki, "member-user")
    if attacker == "no-cert":  # trusts the swarm's CA but has no certificate of its own
        return {"transport/link/tls": tls}
    if attacker in ("outsider-cn", "member-cert"):
        cert, key = pki.outsider if attacker == "outsider-cn" else pki.member
        tls |= {"connect_certificate": str(cert), "connect_private_key": str(key), "enable_mtls": True}
        return {"transport/link/tls": tls}
    if attacker == "wrong-ca":
        cert, key = pki.stranger
        return {
            "transport/link/tls": {
                "root_ca_certificate": str(pki.stranger_ca),
                "connect_certificate": str(cert),
                "connect_private_key": str(key),
                "enable_mtls": True,
                "verify_name_on_connect": False,
            }
        }
    users = {
        "no-password": None,
        "wrong-password": ("alpha", "guessed"),
        "unknown-user": ("gamma", "beta-password"),
        "member-user": ("alpha", "alpha-password"),
    }
    if attacker in users:
        credentials = users[attacker]
        if credentials is None:
            return {}
        return {"transport/auth/usrpwd": {"user": credentials[0], "password": credentials[1]}}
    assert attacker == "anyone", attacker
    return {}


class Attacker:
    """An outside zenoh session connected to ``endpoints``, listening to everything of ``swarm``."""

    def __init__(self, swarm: str, endpoints: list[str], settings: dict[str, object]) -> None:
        config = zenoh.Config()
        config.insert_json5("mode", '"peer"')
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("listen/endpoints", "[]")
        config.insert_json5("connect/endpoints", json.dumps(endpoints))
        for path, value in settings.items():
            config.insert_json5(path, json.dumps(value))
        self.swarm = swarm
        self.heard: list[str] = []
        self.session = zenoh.open(config)
        self.session.declare_subscriber(keys.swarm_selector(swarm), self._heard)
        self.session.liveliness().declare_subscriber(
            keys.liveliness_selector(swarm), self._heard, history=True
        )

    def _heard(self, sample: zenoh.Sample) -> None:
        self.heard.append(str(sample.key_expr))

    def heard_a_state(self) -> bool:
        return any(key.endswith("/state") for key in self.heard)

    def query_liveliness(self) -> None:
        """Ask for the swarm's liveliness tokens (what it hears is added to :attr:`heard`)."""
        for reply in self.session.liveliness().get(keys.liveliness_selector(self.swarm), timeout=1.0):
            if reply.ok is not None:
                self.heard.append(str(reply.ok.key_expr))

    def forge(self, t_us: int) -> None:
        """Publish a forged state of vehicle 1 (far away), a forged epoch and a forged stand."""
        state = dataclasses.replace(state_for(1, t_us, 0), pos_enu_m=(666.0, 666.0, 666.0))
        self.session.put(keys.state_key(self.swarm, 1), encode_state(state))
        self.session.put(keys.formation_key(self.swarm), encode_epoch(forged_epoch()))
        self.session.put(keys.stand_key(self.swarm), encode_stand(StandingPosition(1, 0.0, 0.0, 0.0)))

    def close(self) -> None:
        self.session.close()


def forged_epoch() -> FormationEpoch:
    return FormationEpoch(
        FORGED_EPOCH,
        "forged",
        0,
        {1: 0, 2: 0},
        {0: 1},
        {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)},
        edges=((2, 1),),
    )


def wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Poll ``condition`` (a zenoh session gives no event for 'heard something') until the timeout."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


@pytest.fixture
def members() -> Iterator[Callable[..., tuple[NeighbourChannel, NeighbourChannel, list[str]]]]:
    """Open vehicles 1 and 2 with ``security``, each with its own session (a real link between them)."""
    opened: list[NeighbourChannel] = []

    def open_members(
        security: ChannelSecurity | None,
    ) -> tuple[NeighbourChannel, NeighbourChannel, list[str]]:
        first, second = (f"tcp/127.0.0.1:{free_tcp_port()}" for _ in range(2))
        swarm = f"s{first.rsplit(':', 1)[1]}"
        if security is not None:
            security = load_secrets(Path(security.source), swarm)
        one = NeighbourChannel(swarm, 1, [2], ChannelConfig(listen=[first], security=security))
        opened.append(one)
        two = NeighbourChannel(
            swarm, 2, [1], ChannelConfig(listen=[second], connect=[first], security=security)
        )
        opened.append(two)
        assert one.wait_for_presence([2], WAIT_S) == frozenset()
        assert two.wait_for_presence([1], WAIT_S) == frozenset()
        return one, two, [first, second]

    yield open_members
    for channel in opened:
        channel.close()


CASES = [
    # (security of the members, attacker, admitted)
    ("tls", "no-cert", False),
    ("tls", "wrong-ca", False),
    ("tls", "outsider-cn", False),  # a certificate of the swarm's own CA, but not a member's name
    ("tls", "member-cert", True),  # control: the same attack with a member's certificate
    ("usrpwd", "no-password", False),
    ("usrpwd", "wrong-password", False),
    ("usrpwd", "unknown-user", False),  # a user the dictionary does not know
    ("both", "outsider-cn", False),
    ("both", "member-cert", False),  # a member's certificate but no password
    ("both", "member-both", True),  # control
    ("usrpwd", "member-user", True),  # control
    ("none", "anyone", True),  # control: without security anyone reads and forges (the issue)
]


@pytest.mark.parametrize(("kind", "attacker_kind", "admitted"), CASES)
def test_an_outside_session_reads_nothing_and_changes_nothing(
    pki: Pki, members, kind: str, attacker_kind: str, admitted: bool
) -> None:
    security = None if kind == "none" else load_secrets(write_secrets(pki, kind), "placeholder")
    one, two, endpoints = members(security)
    if kind in ("tls", "both"):  # what the members listen on: TLS, the tcp/ endpoints upgraded
        endpoints = [endpoint.replace("tcp/", "tls/") for endpoint in endpoints]
    attacker = Attacker(one.swarm, endpoints, attacker_settings(pki, attacker_kind))
    try:
        # Reading: the members publish for READ_WINDOW_S (or, when the attacker is admitted, until
        # it hears them), and hear each other all along.
        t_us, deadline = 0, time.monotonic() + READ_WINDOW_S
        while t_us == 0 or (time.monotonic() < deadline and not (admitted and attacker.heard_a_state())):
            t_us += STEP_US
            one.publish_state(state_for(1, t_us, one.next_seq()))
            two.publish_state(state_for(2, t_us, two.next_seq()))
            time.sleep(0.02)
        assert two.wait_for_step(t_us, WAIT_S)[1] == state_for(1, t_us, t_us // STEP_US - 1)
        attacker.query_liveliness()
        if (kind, attacker_kind) == ("tls", "outsider-cn"):  # linked to both: access control keeps it out
            assert wait_for(lambda: len(list(attacker.session.info.peers_zid())) == 2, WAIT_S)
        if admitted:
            assert wait_for(lambda: any("/alive/" in key for key in attacker.heard), WAIT_S)
            assert attacker.heard_a_state()
        else:
            assert attacker.heard == [], f"the {attacker_kind} attacker read {attacker.heard[:5]}"

        # Forging: the members stop publishing; the attacker forges for FORGE_WINDOW_S (or, when
        # admitted, until vehicle 2 takes its epoch).
        before = (one.stats, two.stats)
        token = attacker.session.liveliness().declare_token(keys.liveliness_key(one.swarm, FORGED_SYSID))
        deadline = time.monotonic() + FORGE_WINDOW_S
        while time.monotonic() < deadline and not (admitted and two.epoch(FORGED_EPOCH)):
            attacker.forge(t_us + STEP_US)
            time.sleep(0.02)
        if admitted:
            assert two.wait_for_epoch(FORGED_EPOCH, WAIT_S) == forged_epoch()
            assert two.wait_for_presence([FORGED_SYSID], WAIT_S) == frozenset()
            assert wait_for(lambda: two.latest(1)[0].pos_enu_m == (666.0, 666.0, 666.0), WAIT_S)  # type: ignore[index]
        else:
            assert (one.stats, two.stats) == before  # nothing received: no state, no epoch, no error
            assert one.latest_epoch() is None and two.latest_epoch() is None
            assert FORGED_SYSID not in one.alive() | two.alive()
            assert one.stand_of(1) is None and two.stand_of(1) is None
            assert two.latest(1)[0] == state_for(1, t_us, t_us // STEP_US - 1)  # type: ignore[index]
        token.undeclare()
    finally:
        attacker.close()


# --- loopback only without security -----------------------------------------------------------------


def _listening(port: int) -> set[str]:
    """Local addresses of the TCP sockets listening on ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                found.add(address)
    return found


LOOPBACK_V4 = "0100007F"  # 127.0.0.1 as /proc/net/tcp writes it
ANY_V4 = "00000000"


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux's /proc/net/tcp")
def test_without_security_the_channel_listens_on_loopback_only_and_says_so(
    pki: Pki, caplog: pytest.LogCaptureFixture
) -> None:
    port = free_tcp_port()
    with caplog.at_level(logging.WARNING, logger="gcs.agents.neighbours"):
        channel = NeighbourChannel(f"l{port}", 1, [], ChannelConfig(listen=[f"tcp/0.0.0.0:{port}"]))
    try:
        assert _listening(port) == {LOOPBACK_V4}
    finally:
        channel.close()
    assert len(caplog.records) == 1
    message = caplog.records[0].getMessage()
    assert "tcp/0.0.0.0:" in message and "listens on loopback only" in message and "zenoh.secrets" in message

    # With security the same endpoint is honoured (as TLS), and nothing is said.
    caplog.clear()
    security = load_secrets(write_secrets(pki, "tls"), f"l{port}")
    port = free_tcp_port()
    with caplog.at_level(logging.WARNING, logger="gcs.agents.neighbours"):
        channel = NeighbourChannel(
            f"l{port}", 1, [], ChannelConfig(listen=[f"tcp/0.0.0.0:{port}"], security=security)
        )
    try:
        assert _listening(port) == {ANY_V4}
    finally:
        channel.close()
    assert caplog.records == []


def test_endpoints_follow_the_security() -> None:
    plain = session_endpoints("peer", ["tcp/0.0.0.0:7447", "tcp/[::]:7448"], ["tcp/10.0.0.2:7447"], None)
    assert plain.listen == ("tcp/127.0.0.1:7447", "tcp/[::1]:7448")
    assert plain.connect == ("tcp/10.0.0.2:7447",)
    assert "tcp/10.0.0.2:7447" in plain.warning and "loopback only" in plain.warning
    assert session_endpoints("peer", [], ["tcp/10.0.0.2:7447"], None).listen == ("tcp/127.0.0.1:0",)
    assert session_endpoints("peer", ["tcp/127.0.0.1:7447"], [], None).warning == ""

    tls = ChannelSecurity("alpha", "s.yaml", tls=TlsFiles("ca", "cert", "key"), cert_common_names=("m",))
    secured = session_endpoints("peer", ["tcp/0.0.0.0:7447"], ["tcp/10.0.0.2:7447"], tls)
    assert secured == SessionEndpoints(("tls/0.0.0.0:7447",), ("tls/10.0.0.2:7447",), "")
    # An ephemeral listener: on every interface only when it connects to another host.
    assert session_endpoints("peer", [], ["tls/10.0.0.2:7447"], tls).listen == ("tls/0.0.0.0:0",)
    assert session_endpoints("peer", [], ["tcp/127.0.0.1:7447"], tls).listen == ("tls/127.0.0.1:0",)
    with pytest.raises(UserError, match=r"'udp/127.0.0.1:7447' cannot carry the TLS of s\.yaml"):
        session_endpoints("peer", ["udp/127.0.0.1:7447"], [], tls)

    users = ChannelSecurity("alpha", "s.yaml", usrpwd=Credentials("u", "p", "d"))
    spread = session_endpoints("peer", [], ["tcp/10.0.0.2:7447"], users)
    assert spread.listen == ("tcp/0.0.0.0:0",) and "not encrypted" in spread.warning
    with pytest.raises(UserError, match=r"is TLS but s\.yaml has no tls section"):
        session_endpoints("peer", ["tls/127.0.0.1:7447"], [], users)


# --- the secrets file ---------------------------------------------------------------------------------


def test_a_secrets_file_becomes_tls_authentication_and_a_members_only_acl(pki: Pki) -> None:
    security = load_secrets(write_secrets(pki, "both"), "alpha")
    assert security.tls is not None and Path(security.tls.private_key) == pki.member[1]
    assert security.usrpwd is not None and "alpha-password" not in repr(security)
    assert security.cert_common_names == (MEMBER_CN,)


def _bad(pki: Pki, edit: Callable[[dict], None]) -> Path:
    path = write_secrets(pki, "both")
    document = yaml.safe_load(path.read_text())
    edit(document)
    path.write_text(yaml.safe_dump(document))
    return path


BAD_SECRETS = [
    (lambda d: d["tls"].update(private_key="absent.key"), r"tls\.private_key: .*absent\.key is not a file"),
    (lambda d: d["tls"].update(certificate="users.txt"), r"tls\.certificate: .*users\.txt is not a PEM file"),
    (
        lambda d: d["tls"].update(private_key="outsider.key"),
        r"tls\.certificate, tls\.private_key: .*KEY_VALUES_MISMATCH",
    ),
    (
        lambda d: d["tls"].update(root_ca_certificate="alpha-member.key"),
        r"tls\.root_ca_certificate: .* no usable",
    ),
    (lambda d: d["usrpwd"].update(dictionary_file="."), r"usrpwd\.dictionary_file: .* is not a file"),
    (lambda d: d["usrpwd"].pop("password"), r"usrpwd\.password: Field required"),
    (lambda d: d.update(members={}), r"members\.cert_common_names: name the certificates"),
    (lambda d: d.pop("members"), r"members\.cert_common_names: name the certificates"),
    (lambda d: d.update(passwd="x"), r"passwd: Extra inputs are not permitted"),
    (lambda d: (d.pop("tls"), d.pop("usrpwd")), r"give tls or usrpwd"),
    (lambda d: d.pop("tls"), r"members\.cert_common_names needs tls"),
]


@pytest.mark.parametrize(("edit", "message"), BAD_SECRETS)
def test_a_bad_secrets_file_is_one_line_naming_the_file_and_field(
    pki: Pki, edit: Callable[[dict], None], message: str
) -> None:
    path = _bad(pki, edit)
    with pytest.raises(UserError, match=message) as raised:
        load_secrets(path, "alpha")
    assert str(raised.value).startswith(f"{path}: ") and "\n" not in str(raised.value)


def test_a_missing_or_unreadable_secrets_file_is_one_line(pki: Pki, tmp_path: Path) -> None:
    mission = tmp_path / "mission.yaml"
    with pytest.raises(UserError, match=r"absent\.yaml") as raised:
        mission_security("absent.yaml", mission, "alpha")
    assert "\n" not in str(raised.value)
    with pytest.raises(UserError, match=r"directory|not a regular file"):
        mission_security(".", mission, "alpha")
    assert mission_security(None, mission, "alpha") is None
    relative = mission_security(write_secrets(pki, "tls").name, pki.directory / "mission.yaml", "alpha")
    assert relative is not None and relative.tls is not None


# --- a whole flight while an outsider attacks ---------------------------------------------------------


class Flooder:
    """Outside sessions forging, at the control rate, what issue 12's attacks forged: far states with
    a never-ending time for every vehicle, epochs that collapse the formation, and liveliness
    tokens that come and go (a forged 'left')."""

    def __init__(self, attackers: list[Attacker], sysids: list[int]) -> None:
        self.attackers, self.sysids = attackers, sysids
        self.stop = threading.Event()
        self.sent = 0
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        number = 0
        while not self.stop.wait(0.02):
            number += 1
            for attacker in self.attackers:
                session, swarm = attacker.session, attacker.swarm
                for sysid in self.sysids:
                    state = dataclasses.replace(
                        state_for(sysid, 999_999_995_000_000, number), pos_enu_m=(120.0, 140.0, 10.0)
                    )
                    session.put(keys.state_key(swarm, sysid), encode_state(state))
                epoch = FormationEpoch(
                    number,
                    "forged",
                    0,
                    dict.fromkeys(self.sysids, 0),
                    {0: self.sysids[0]},
                    dict.fromkeys(self.sysids, (0.0, 0.0, 0.0)),
                    edges=tuple((j, self.sysids[0]) for j in self.sysids[1:]),
                )
                session.put(keys.formation_key(swarm), encode_epoch(epoch))
                token = session.liveliness().declare_token(
                    keys.liveliness_key(swarm, self.sysids[number % 4])
                )
                token.undeclare()
                self.sent += 1

    def __enter__(self) -> Flooder:
        self.thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop.set()
        self.thread.join(WAIT_S)


@pytest.mark.scenario
def test_a_secured_flight_flies_as_if_alone_while_outsiders_read_and_forge(pki: Pki, tmp_path: Path) -> None:
    """Scenario 1 with TLS and agents in processes, attacked all along through the supervisor's
    endpoint by a session with the swarm CA's certificate of a non-member and one with none: the
    attackers hear nothing, and the metrics are byte for byte those of the unattacked, unsecured
    flight (lockstep is deterministic, so any forged sample that got through would show)."""
    port = free_tcp_port()
    secrets = write_secrets(pki, "tls")
    document = yaml.safe_load((MISSIONS / "paper-s1-diamond.yaml").read_text())
    document["zenoh"] = {"listen": [f"tls/127.0.0.1:{port}"], "secrets": secrets.name}
    mission = pki.directory / "s1-secured.yaml"
    mission.write_text(yaml.safe_dump(document))
    swarm, sysids = document["swarm"], [v["system_id"] for v in document["vehicles"]]
    endpoint = [f"tls/127.0.0.1:{port}"]
    plain = Supervisor(MISSIONS / "paper-s1-diamond.yaml", tmp_path / "plain").run()
    assert plain.ok, plain.reasons

    supervisor = Supervisor(mission, tmp_path / "attacked", agents="processes")
    # Who listens and who forges are separate sessions: a session hears its own publications.
    kinds = ("outsider-cn", "no-cert")
    spies = [Attacker(swarm, endpoint, attacker_settings(pki, kind)) for kind in kinds]
    forgers = [Attacker(swarm, endpoint, attacker_settings(pki, kind)) for kind in kinds]
    try:
        with Flooder(forgers, sysids) as flooder:
            attacked = supervisor.run()
            for spy in spies:
                spy.query_liveliness()
    finally:
        for attacker in spies + forgers:
            attacker.close()
    assert attacked.ok, attacked.reasons
    assert flooder.sent > 100
    assert [spy.heard for spy in spies] == [[], []]
    assert (tmp_path / "attacked" / "metrics.json").read_bytes() == (
        tmp_path / "plain" / "metrics.json"
    ).read_bytes()


def test_run_refuses_a_mission_whose_secrets_file_is_missing_in_one_line(tmp_path: Path) -> None:
    document = yaml.safe_load((MISSIONS / "paper-s1-diamond.yaml").read_text())
    document["zenoh"] = {"secrets": "absent-secrets.yaml"}
    mission = tmp_path / "s1.yaml"
    mission.write_text(yaml.safe_dump(document))
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "run", str(mission), "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(tmp_path / "absent-secrets.yaml") in lines[0], lines
    assert not (tmp_path / "run" / "vehicle-1.tlog").exists()
