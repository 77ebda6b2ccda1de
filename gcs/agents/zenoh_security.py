"""Who may join the neighbour channel: zenoh's TLS, user/password authentication and access control.

Without security anyone who reaches a zenoh endpoint of the swarm reads every state at the
control rate and can publish states, formation epochs and liveliness tokens that the agents
obey (issue 12: forged epochs made vehicles collide). This module turns a **secrets file**,
referenced by the mission's ``zenoh.secrets`` and never inlined in the mission, into the parts
of zenoh's own configuration that keep strangers out, and decides which endpoints a session may
listen on. It builds plain data; :mod:`gcs.agents.neighbours` (the only module that imports
zenoh) inserts it into the session's configuration.

The secrets file (YAML or JSON; relative paths are relative to the secrets file)::

    tls:                                  # mutual TLS: every link encrypted, both ends certified
      root_ca_certificate: ca.pem         # the swarm's own CA: a peer must show a certificate it signed
      certificate: member.pem             # this host's certificate, for listening and connecting
      private_key: member.key             # its PKCS#8 PEM key
    usrpwd:                               # zenoh's user/password authentication
      user: alpha
      password: "…"
      dictionary_file: users.txt          # the ``user:password`` lines this host accepts
    members:                              # access control: who may read and publish the swarm's keys
      cert_common_names: [alpha-member]   # certificate common names (required with tls)
      interfaces: [veth0]                 # optional: only peers reached through these interfaces

At least one of ``tls`` and ``usrpwd`` is needed. The access-control list is always installed,
with ``default_permission: deny`` and one rule allowing every message type on the swarm's keys
(:func:`protocols.keys.swarm_selector`) to the members only, in both directions. With ``tls``
the members are named by their certificates' common names, so a peer that passes the TLS
handshake but is not a member (another project's certificate from a shared lab CA) still
receives and injects nothing. With ``usrpwd`` alone the members are the users of the
dictionary: zenoh learns a peer's user name only on the side that accepted the link (measured:
an access-control subject by user name cut the connecting member off from the listening one),
so in a peer mesh, where every session both listens and connects, user names cannot name
subjects; the list then only confines authenticated peers to the swarm's keys.

Endpoints (:func:`session_endpoints`):

* with ``tls`` every link is TLS: ``tcp/`` endpoints are upgraded to ``tls/`` (never the other
  way), other protocols are refused;
* without any security every listener is bound to loopback (a non-loopback listen address is
  replaced by ``127.0.0.1``) and a warning says so when the mission's endpoints span hosts;
* with ``usrpwd`` alone, links are authenticated but not encrypted: a warning says so when the
  endpoints span hosts;
* a peer given no listen endpoint listens on an ephemeral port (so that peers told of it by
  zenoh's gossip connect directly): on loopback when everything it connects to is local, else
  on every interface (only when secured).

TLS name checks on connect are off: peers listen on ephemeral ports of whatever address their
host has, so certificates cannot name them; membership is proven by the CA's signature (mutual
TLS) and the common name in the access-control list instead. Links close when a certificate
expires.
"""

from __future__ import annotations

import ipaddress
import os
import re
import ssl
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from protocols import keys
from protocols.errors import UserError
from protocols.mission_file import read_bounded_document

_WHAT = "zenoh secrets file"
_NAME = Field(min_length=1, max_length=256)
_NAMES = Field(default_factory=list, max_length=256)
# Every message type zenoh's access control knows: members may do anything on the swarm's keys.
_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
_ENDPOINT = re.compile(r"^(?P<protocol>[a-z0-9-]+)/(?P<address>[^?#]*)(?P<rest>[?#].*)?$")
_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe", "vsock")


@dataclass(frozen=True)
class TlsFiles:
    """Paths of the PEM files of mutual TLS (absolute, checked readable when loaded)."""

    root_ca_certificate: str
    certificate: str
    private_key: str


@dataclass(frozen=True)
class Credentials:
    """zenoh user/password authentication: what this session presents and what it accepts."""

    user: str
    password: str = field(repr=False)
    dictionary_file: str


@dataclass(frozen=True)
class ChannelSecurity:
    """The security of one swarm's neighbour channel, from its secrets file (hashable: sessions
    are shared by equal configurations).

    Attributes:
        swarm: the swarm id whose keys the members may use.
        source: the secrets file, for messages.
        tls: mutual TLS files, or None.
        usrpwd: user/password authentication, or None.
        cert_common_names: certificate common names of the members (with tls).
        interfaces: network interfaces members must be reached through (empty: any).
    """

    swarm: str
    source: str
    tls: TlsFiles | None = None
    usrpwd: Credentials | None = None
    cert_common_names: tuple[str, ...] = ()
    interfaces: tuple[str, ...] = ()


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class _Tls(_Strict):
    root_ca_certificate: str = _NAME
    certificate: str = _NAME
    private_key: str = _NAME


class _Usrpwd(_Strict):
    user: str = _NAME
    password: str = _NAME
    dictionary_file: str = _NAME


class _Members(_Strict):
    cert_common_names: list[str] = _NAMES
    interfaces: list[str] = _NAMES


class _Secrets(_Strict):
    tls: _Tls | None = None
    usrpwd: _Usrpwd | None = None
    members: _Members = _Members()


def mission_security(secrets: str | None, mission_path: Path, swarm: str) -> ChannelSecurity | None:
    """The channel security of a mission: its ``zenoh.secrets`` file (relative to the mission
    file) loaded, or None when the mission names none.

    Raises:
        UserError: see :func:`load_secrets`.
    """
    if secrets is None:
        return None
    return load_secrets(Path(mission_path).parent / secrets, swarm)


def load_secrets(path: Path, swarm: str) -> ChannelSecurity:
    """Read and check a secrets file (see the module docstring) for ``swarm``.

    Raises:
        UserError: the file is missing, unreadable or malformed, a field is wrong or missing, or a
            file it names is missing, unreadable or not PEM; one line naming the file and field.
    """
    data, _node = read_bounded_document(path, _WHAT)
    try:
        secrets = _Secrets.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "(top level)"
        raise UserError(f"{path}: {where}: {first['msg']} (see docs/SECURITY.md).") from None
    if secrets.tls is None and secrets.usrpwd is None:
        raise UserError(f"{path}: give tls or usrpwd (or both): the file secures nothing without them.")
    members = secrets.members
    if secrets.tls is not None and not members.cert_common_names:
        raise UserError(
            f"{path}: members.cert_common_names: name the certificates of the swarm's members; "
            "nobody else may then read or publish its keys."
        )
    if members.cert_common_names and secrets.tls is None:
        raise UserError(f"{path}: members.cert_common_names needs tls (the names come from certificates).")
    base = Path(path).parent
    tls = None
    if secrets.tls is not None:
        tls = TlsFiles(
            *(
                _readable(path, f"tls.{name}", base / getattr(secrets.tls, name), pem=True)
                for name in ("root_ca_certificate", "certificate", "private_key")
            )
        )
        _check_tls(path, tls)
    usrpwd = None
    if secrets.usrpwd is not None:
        dictionary = _readable(
            path, "usrpwd.dictionary_file", base / secrets.usrpwd.dictionary_file, pem=False
        )
        usrpwd = Credentials(secrets.usrpwd.user, secrets.usrpwd.password, dictionary)
    return ChannelSecurity(
        swarm=keys.validate_swarm_id(swarm),
        source=str(path),
        tls=tls,
        usrpwd=usrpwd,
        cert_common_names=tuple(members.cert_common_names),
        interfaces=tuple(members.interfaces),
    )


def _readable(secrets_path: Path, field_name: str, path: Path, *, pem: bool) -> str:
    """``path`` made absolute, once it is known to be a readable regular file (PEM when ``pem``)."""
    try:
        if not path.is_file():
            raise UserError(f"{secrets_path}: {field_name}: {path} is not a file (missing, or a directory).")
        with path.open("rb") as file:
            head = file.read(4096)
    except OSError as error:
        raise UserError(f"{secrets_path}: {field_name}: cannot read {path}: {error.strerror}.") from None
    if pem and b"-----BEGIN " not in head:
        raise UserError(f"{secrets_path}: {field_name}: {path} is not a PEM file (no '-----BEGIN').")
    return os.path.abspath(path)


def _check_tls(secrets_path: Path, tls: TlsFiles) -> None:
    """Parse the TLS files as zenoh will (the standard library's TLS does the same checks): a CA
    certificate, and a certificate with its own unencrypted private key, so that a wrong file is
    named now rather than as a link that never comes up."""
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        context.load_verify_locations(cafile=tls.root_ca_certificate)
    except ssl.SSLError as error:
        raise UserError(
            f"{secrets_path}: tls.root_ca_certificate: {tls.root_ca_certificate} holds no usable "
            f"certificate ({error.reason or error})."
        ) from None
    try:
        # An empty password: an encrypted key fails here instead of prompting (zenoh cannot read one).
        context.load_cert_chain(tls.certificate, tls.private_key, password=lambda: b"")
    except ssl.SSLError as error:
        raise UserError(
            f"{secrets_path}: tls.certificate, tls.private_key: {tls.certificate} and "
            f"{tls.private_key} are not a certificate and its unencrypted private key "
            f"({error.reason or error})."
        ) from None


def security_settings(security: ChannelSecurity | None) -> dict[str, Any]:
    """zenoh configuration entries (path -> JSON value) that enforce ``security``; empty for None."""
    if security is None:
        return {}
    settings: dict[str, Any] = {}
    if security.tls is not None:
        tls = security.tls
        settings["transport/link/tls"] = {
            "root_ca_certificate": tls.root_ca_certificate,
            "listen_certificate": tls.certificate,
            "listen_private_key": tls.private_key,
            "connect_certificate": tls.certificate,
            "connect_private_key": tls.private_key,
            "enable_mtls": True,
            "verify_name_on_connect": False,
            "close_link_on_expiration": True,
        }
    if security.usrpwd is not None:
        settings["transport/auth/usrpwd"] = {
            "user": security.usrpwd.user,
            "password": security.usrpwd.password,
            "dictionary_file": security.usrpwd.dictionary_file,
        }
    subject: dict[str, list[str]] = {}
    for name in ("cert_common_names", "interfaces"):
        if getattr(security, name):
            subject[name] = list(getattr(security, name))
    settings["access_control"] = {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {
                "id": "swarm-keys",
                "messages": list(_MESSAGES),
                "flows": ["ingress", "egress"],
                "permission": "allow",
                "key_exprs": [keys.swarm_selector(security.swarm)],
            }
        ],
        "subjects": [{"id": "members", **subject}],
        "policies": [{"id": "members-on-swarm-keys", "rules": ["swarm-keys"], "subjects": ["members"]}],
    }
    return settings


@dataclass(frozen=True)
class SessionEndpoints:
    """The endpoints a session really uses, and a warning for the person running it (or "")."""

    listen: tuple[str, ...]
    connect: tuple[str, ...]
    warning: str = ""


def session_endpoints(
    mode: str, listen: Sequence[str], connect: Sequence[str], security: ChannelSecurity | None
) -> SessionEndpoints:
    """The listen and connect endpoints of a session under ``security`` (see the module docstring).

    Raises:
        UserError: an endpoint's protocol cannot carry the configured security.
    """
    tls = security is not None and security.tls is not None
    listen_out = [_secured(e, security) for e in listen]
    connect_out = [_secured(e, security) for e in connect]
    if mode == "peer" and not listen_out:
        local = all(_is_local(e) for e in connect_out)
        host = "127.0.0.1" if local or security is None else "0.0.0.0"
        listen_out = [f"{'tls' if tls else 'tcp'}/{host}:0"]
    spans = [e for e in (*listen, *connect) if not _is_local(e)]
    warning = ""
    if security is None:
        listen_out = [_on_loopback(e) for e in listen_out]
        if spans:
            warning = (
                f"zenoh: the mission's endpoints {spans} reach beyond this host but it names no "
                "zenoh.secrets, so the neighbour channel listens on loopback only and anyone on the "
                "network path could read and forge states; give a secrets file with tls to fly "
                "across hosts (docs/SECURITY.md)."
            )
    elif not tls and spans:
        warning = (
            f"zenoh: {security.source} has usrpwd but no tls, so states to and from {spans} are "
            "authenticated but not encrypted: anyone on the network path can read them; add tls."
        )
    return SessionEndpoints(tuple(listen_out), tuple(connect_out), warning)


def _parts(endpoint: str) -> tuple[str, str, str]:
    match = _ENDPOINT.match(endpoint)
    if match is None:
        raise UserError(f"The zenoh endpoint {endpoint!r} is not of the form 'tcp/127.0.0.1:7447'.")
    return match["protocol"], match["address"], match["rest"] or ""


def _host(address: str) -> str:
    host = address.rsplit(":", 1)[0] if ":" in address else address
    return host[1:-1] if host.startswith("[") and host.endswith("]") else host


def _is_local(endpoint: str) -> bool:
    """Whether ``endpoint`` stays on this host (loopback, a local socket); unspecified is not."""
    protocol, address, _rest = _parts(endpoint)
    if protocol in _LOCAL_PROTOCOLS:
        return True
    host = _host(address)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: assume another host


def _on_loopback(endpoint: str) -> str:
    """``endpoint`` with its address moved to loopback (the same port), when it is not local."""
    if _is_local(endpoint):
        return endpoint
    protocol, address, rest = _parts(endpoint)
    port = address.rsplit(":", 1)[1] if ":" in address else "0"
    try:
        v6 = ipaddress.ip_address(_host(address)).version == 6
    except ValueError:
        v6 = False
    return f"{protocol}/{'[::1]' if v6 else '127.0.0.1'}:{port}{rest}"


def _secured(endpoint: str, security: ChannelSecurity | None) -> str:
    """``endpoint`` as ``security`` needs it: TLS links upgraded from TCP, others refused."""
    if security is None:
        return endpoint
    protocol, address, rest = _parts(endpoint)
    if security.tls is not None:
        if protocol in ("tcp", "tls"):
            return f"tls/{address}{rest}"
        raise UserError(
            f"The zenoh endpoint {endpoint!r} cannot carry the TLS of {security.source}; "
            "use tls/ (or tcp/) endpoints."
        )
    if protocol == "tls":
        raise UserError(f"The zenoh endpoint {endpoint!r} is TLS but {security.source} has no tls section.")
    return endpoint
