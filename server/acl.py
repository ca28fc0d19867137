"""Access control for a MeshDMP deployment, with zenoh's own security.

Who may do what is decided by zenoh itself, on the node where sessions are
*accepted* (the router, or a server that listens): user/password authentication
(``transport/auth/usrpwd``) names every session, and an ACL with
``default_permission: "deny"`` allows each name only its messages. Nothing is
checked in the payload: a request that reaches a server was already allowed.

Roles (one zenoh user name each; see :data:`ROLES`):

========== ===================================================================
``admin``    everything an operator may, plus the admin keys
             ``meshdmp/v1/admin/**`` (cache warm-up, skill delete: everything that
             changes a server other than fitting)
``operator`` queries on meshes, fit, skills list/get, plan, stream start/stop and
             status; liveliness of the servers; may watch (subscribe to) streams
``planner``  the server and its streamer process: declares the server's queryables
             (:data:`SERVER_QUERYABLE_KEYS`, the admin keys among them) and its
             liveliness token, receives their queries and replies, and is the **only**
             identity that may publish set-points and stream control messages. It sends
             no query and subscribes to nothing (the server needs neither), so its
             credential cannot reach an admin key or anything else as a client
``bridge``   one robot-side bridge: subscribes to **its own** stream
             ``meshdmp/v1/stream/{stream_id}/{setpoints,control}`` only (and may stop
             it), watches the server tokens
========== ===================================================================

Everything else is denied: a session with a wrong password, or none, cannot even
open a link to a router (``mode: "client"``) or gets nothing through it (peer
mode); an authenticated session gets nothing outside its rules. zenoh drops a
refused query without a reply, so the client sees *no reply* and says "no
server, or access control refuses this session" (:class:`~meshdmp.errors.NoServerError`).

zenoh's user/password authentication is one-way (the connecting side proves who
it is), so the ACL is enforced on the accepting node; a session in ``client``
mode has no ACL of its own (:func:`meshdmp.protocol.zconfig.make_config` disables it
there: it would refuse the traffic of its own, unauthenticated, router).

Under the passwords, every link is TLS with mutual authentication
(:func:`tls_section`): each session presents its identity's certificate, signed by the
deployment's CA, and verifies its peer's against that CA (``enable_mtls``,
``verify_name_on_connect``), so nobody on the network reads the key expressions or the
set-points, alters one in flight, or opens a link without a certificate of this deployment
(:mod:`meshdmp.server.certificates` writes them). The endpoints come from the command line:
``tls/HOST:PORT``.

``python -m meshdmp.server.acl OUT_DIR`` writes a complete set of configuration
files with fresh random passwords and certificates (:func:`write_deployment`);
``docker/zenoh/`` holds such configs with example passwords (``--example``, certificates not
shipped: ``docker/check.sh`` writes a fresh set), used by ``docker/compose.yaml``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import secrets
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from meshdmp.errors import ConfigError
from meshdmp.protocol import keys
from meshdmp.server import certificates

#: the roles an identity may have
ROLES = ("admin", "operator", "planner", "bridge")

P = keys.PREFIX
#: query keys of an operator (every request that does not change a server, plus fit)
OPERATOR_QUERY_KEYS = (f"{P}/meshes/*", f"{P}/geometry/*", f"{P}/fit/*", keys.SKILLS_LIST,
                       keys.SKILLS_GET, f"{P}/plan/*", f"{P}/streams/start/*", keys.STREAM_STOP_ALL,
                       keys.STATUS_ALL)
#: query keys only the admin may use
ADMIN_QUERY_KEYS = (f"{keys.ADMIN}/**",)
#: the two publication keys of every stream
STREAM_KEYS = (f"{P}/stream/*/setpoints", f"{P}/stream/*/control")
#: the state every bridge publishes about its own stream (the planner reads the limits)
BRIDGE_STATE_KEYS = (keys.BRIDGE_STATE_ALL,)
#: every key a server declares a queryable on (server/service.py ``Server.start``): the
#: planner receives queries on these and replies, it never sends one
SERVER_QUERYABLE_KEYS = (f"{P}/meshes/*", f"{P}/geometry/*", f"{P}/fit/*", keys.SKILLS_LIST,
                         keys.SKILLS_GET, f"{P}/plan/*", f"{P}/streams/start/*", keys.STREAM_STOP_ALL,
                         keys.STATUS_ALL, f"{keys.ADMIN}/warmup/*", keys.SKILLS_DELETE)

#: the identities that accept sessions, with a certificate of their own (and host names)
LISTENERS = ("router", "server")

_USER = re.compile(r"[A-Za-z0-9_.-]{1,64}")


@dataclass(frozen=True)
class Identity:
    """One zenoh user of the deployment.

    Attributes
    ----------
    user, password : str
        Credentials (``transport/auth/usrpwd``); the user name is what the ACL matches.
    role : {"admin", "operator", "planner", "bridge"}
    stream_id : str or None
        Bridges only: the one stream it may follow (default: its user name).
    """

    user: str
    password: str
    role: str
    stream_id: str | None = None

    def __post_init__(self) -> None:
        if not _USER.fullmatch(self.user):
            raise ConfigError(f"user name {self.user!r} is not valid: use 1 to 64 characters "
                              "from A-Z a-z 0-9 _ - .")
        if self.role not in ROLES:
            raise ConfigError(f"role {self.role!r} of {self.user!r} is not one of "
                              f"{', '.join(ROLES)}")
        if not self.password or ":" in self.password or "\n" in self.password:
            raise ConfigError(f"password of {self.user!r} must be non-empty, without ':' or "
                              "line breaks (the dictionary file is 'user:password' lines)")
        if self.role == "bridge":
            keys.check_id(self.stream, what=f"stream id of bridge {self.user!r}")

    @property
    def stream(self) -> str:
        """The stream a bridge follows (its ``stream_id``, else its user name)."""
        return self.stream_id or self.user


def _rule(rid: str, messages: Sequence[str], flows: Sequence[str],
          key_exprs: Iterable[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "messages": list(messages), "flows": list(flows),
            "key_exprs": list(key_exprs)}


def _client_rules(prefix: str, query_keys: Sequence[str]) -> list[dict[str, Any]]:
    """Rules of a session that queries ``query_keys`` (seen from the accepting node)."""
    return [
        # the client's queries come in; replies and the queryables' declarations go out
        # (a peer only sends a query where it knows a matching queryable)
        _rule(f"{prefix}-query", ["query"], ["ingress"], query_keys),
        _rule(f"{prefix}-reply", ["reply", "declare_queryable"], ["egress"], query_keys),
    ]


def _common_rules() -> list[dict[str, Any]]:
    servers = [keys.SERVERS_ALL]
    return [
        # `Client.servers()` and the watchdogs: liveliness of the server tokens
        _rule("servers-watch", ["liveliness_query", "declare_liveliness_subscriber"],
              ["ingress"], servers),
        _rule("servers-tokens", ["liveliness_token"], ["egress"], servers),
    ]


def _planner_rules() -> list[dict[str, Any]]:
    """Rules of the server and its streamer: exactly what they declare, answer and publish."""
    served = list(SERVER_QUERYABLE_KEYS)
    return [
        # its queryables and its liveliness token come in; the queries for them go out to it
        # and its replies come back; it never sends a query of its own
        _rule("planner-queryables", ["declare_queryable", "reply"], ["ingress"], served),
        _rule("planner-queries", ["query"], ["egress"], served),
        _rule("planner-token", ["liveliness_token"], ["ingress"], [keys.SERVERS_ALL]),
        # it publishes the streams; it may learn who subscribes (write-side filtering), but
        # may not subscribe itself
        _rule("planner-publish", ["put"], ["ingress"], STREAM_KEYS),
        _rule("planner-subscribers", ["declare_subscriber"], ["egress"], STREAM_KEYS),
        *_bridge_state_watch_rules(),
    ]


def _bridge_state_watch_rules() -> list[dict[str, Any]]:
    """Reading the bridges' states (planner, operator, admin): subscriptions in, samples out."""
    return [_rule("bridge-state-watch", ["declare_subscriber"], ["ingress"], BRIDGE_STATE_KEYS),
            _rule("bridge-state-samples", ["put"], ["egress"], BRIDGE_STATE_KEYS)]


def access_control(identities: Sequence[Identity]) -> dict[str, Any]:
    """The ``access_control`` section of the accepting node (router or listening server).

    Parameters
    ----------
    identities : sequence of Identity

    Returns
    -------
    dict
        ``{"enabled": true, "default_permission": "deny", "rules": [...], "subjects": [...],
        "policies": [...]}`` (zenoh 1.x schema).
    """
    by_role: dict[str, list[str]] = {r: [] for r in ROLES}
    for ident in identities:
        by_role[ident.role].append(ident.user)
    rules = [
        *_planner_rules(),
        *_client_rules("operator", OPERATOR_QUERY_KEYS),
        *_client_rules("admin", ADMIN_QUERY_KEYS),
        *_common_rules(),
        # watching a stream (read only): subscriptions in, the stream's samples out
        _rule("streams-watch", ["declare_subscriber"], ["ingress"], STREAM_KEYS),
        _rule("streams-samples", ["put"], ["egress"], STREAM_KEYS),
        # every session may learn that the stop queryables exist (peers need it to query)
        _rule("stop-declared", ["declare_queryable"], ["egress"], [keys.STREAM_STOP_ALL]),
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    def role(name: str, users: list[str], rule_ids: list[str]) -> None:
        if users:
            subjects.append({"id": name, "usernames": sorted(users)})
            policies.append({"id": name, "rules": rule_ids, "subjects": [name]})

    client = ["servers-watch", "servers-tokens", "streams-watch", "streams-samples",
              "bridge-state-watch", "bridge-state-samples"]
    role("planner", by_role["planner"], [r["id"] for r in _planner_rules()])
    role("admin", by_role["admin"], ["operator-query", "operator-reply", "admin-query",
                                     "admin-reply", *client])
    role("operator", by_role["operator"], ["operator-query", "operator-reply", *client])
    for ident in sorted((i for i in identities if i.role == "bridge"), key=lambda i: i.user):
        own = [keys.setpoints_key(ident.stream), keys.control_key(ident.stream)]
        stop = [keys.stream_stop_key(ident.stream)]
        rid = f"bridge-{ident.user}"
        state = [keys.bridge_state_key(ident.stream)]
        rules += [_rule(f"{rid}-subscribe", ["declare_subscriber"], ["ingress"], own),
                  _rule(f"{rid}-samples", ["put"], ["egress"], own),
                  _rule(f"{rid}-stop", ["query"], ["ingress"], stop),
                  _rule(f"{rid}-stop-reply", ["reply"], ["egress"], stop),
                  # it publishes its own state (and may learn who reads it)
                  _rule(f"{rid}-state", ["put"], ["ingress"], state),
                  _rule(f"{rid}-state-readers", ["declare_subscriber"], ["egress"], state)]
        role(rid, [ident.user], [f"{rid}-subscribe", f"{rid}-samples", f"{rid}-stop",
                                 f"{rid}-stop-reply", f"{rid}-state", f"{rid}-state-readers",
                                 "stop-declared", "servers-watch", "servers-tokens"])
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def dictionary(identities: Sequence[Identity]) -> str:
    """The ``dictionary_file`` text: one ``user:password`` line per identity."""
    users = [i.user for i in identities]
    dup = sorted({u for u in users if users.count(u) > 1})
    if dup:
        raise ConfigError(f"user name(s) {', '.join(dup)} given twice")
    return "".join(f"{i.user}:{i.password}\n" for i in identities)


def _credentials(ident: Identity) -> dict[str, Any]:
    return {"user": ident.user, "password": ident.password}


def _base(mode: str) -> dict[str, Any]:
    return {"mode": mode, "scouting": {"multicast": {"enabled": False}}}


def tls_section(tls_dir: str, connect_as: str, listen_as: str | None = None) -> dict[str, Any]:
    """The ``transport/link/tls`` section of a session: mutual TLS against the deployment's
    CA (``tls_dir/ca.pem``).

    Parameters
    ----------
    tls_dir : str
        The certificates' directory as the session sees it.
    connect_as : str
        The identity whose certificate the session presents when it connects.
    listen_as : str, optional
        The identity whose certificate it presents to the sessions it accepts (a listener:
        ``router``, ``server``).
    """
    out = {"root_ca_certificate": f"{tls_dir}/ca.pem"}
    if listen_as is not None:
        out |= {"listen_certificate": f"{tls_dir}/{listen_as}.pem",
                "listen_private_key": f"{tls_dir}/{listen_as}-key.pem"}
    return {**out, "connect_certificate": f"{tls_dir}/{connect_as}.pem",
            "connect_private_key": f"{tls_dir}/{connect_as}-key.pem",
            # each side verifies the other's certificate; a client checks that the listener's
            # certificate names the host it connects to; a link ends when a certificate expires
            "enable_mtls": True, "verify_name_on_connect": True,
            "close_link_on_expiration": True}


def _transport(auth: dict[str, Any], tls: dict[str, Any] | None) -> dict[str, Any]:
    out: dict[str, Any] = {"auth": {"usrpwd": auth}}
    if tls is not None:
        out["link"] = {"tls": tls}
    return out


def router_config(identities: Sequence[Identity], dictionary_file: str,
                  tls_dir: str | None = None) -> dict[str, Any]:
    """Zenoh config of the router: authenticates every session and enforces the ACL
    (endpoints come from ``meshdmp router --listen``; with ``tls_dir``, mutual TLS)."""
    conf = _base("router")
    conf["transport"] = _transport({"dictionary_file": dictionary_file},
                                   tls_section(tls_dir, "router", "router") if tls_dir else None)
    conf["access_control"] = access_control(identities)
    return conf


def standalone_server_config(identities: Sequence[Identity], planner: Identity,
                             dictionary_file: str, tls_dir: str | None = None
                             ) -> dict[str, Any]:
    """Zenoh config of a server without a router (it listens; clients connect to it): it
    authenticates and enforces the ACL itself; its streamer connects with ``planner`` (with
    ``tls_dir``: listens with the ``server`` certificate, connects with the planner's)."""
    conf = _base("peer")
    conf["transport"] = _transport({**_credentials(planner), "dictionary_file": dictionary_file},
                                   tls_section(tls_dir, planner.user, "server") if tls_dir
                                   else None)
    conf["access_control"] = access_control(identities)
    return conf


def session_config(ident: Identity, mode: str = "client",
                   tls_dir: str | None = None) -> dict[str, Any]:
    """Zenoh config of one identity's session: its credentials and (with ``tls_dir``) its
    certificate (endpoints from the command line: ``--connect``)."""
    conf = _base(mode)
    conf["transport"] = _transport(_credentials(ident),
                                   tls_section(tls_dir, ident.user) if tls_dir else None)
    return conf


def default_identities(*, bridges: Sequence[str] = ("robot1",), example: bool = False,
                       passwords: dict[str, str] | None = None) -> list[Identity]:
    """``admin``, ``operator``, ``planner`` and one bridge per stream id (user = stream id).

    ``passwords`` (user -> password) are kept; other passwords are random
    (``secrets.token_urlsafe``), or ``change-me-{user}`` with ``example=True``.
    """
    passwords = passwords or {}

    def pw(user: str) -> str:
        if user in passwords:
            return passwords[user]
        return f"change-me-{user}" if example else secrets.token_urlsafe(18)

    out = [Identity(u, pw(u), u) for u in ("admin", "operator", "planner")]
    out += [Identity(b, pw(b), "bridge", stream_id=b) for b in bridges]
    return out


def read_dictionary(path: str | os.PathLike[str]) -> dict[str, str]:
    """``user -> password`` of an existing dictionary file."""
    out = {}
    for n, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not sep:
            raise ConfigError(f"{path}:{n}: expected 'user:password'")
        out[user] = password
    return out


def write_deployment(out_dir: str | os.PathLike[str], identities: Sequence[Identity], *,
                     dictionary_path: str | None = None, example: bool = False,
                     tls: bool = True, tls_path: str | None = None,
                     hosts: Sequence[str] = (), days: int = certificates.DEFAULT_DAYS,
                     renew_certificates: bool = False,
                     write_certificates: bool = True) -> list[Path]:
    """Write the dictionary, the certificates and every zenoh config file of a deployment.

    Parameters
    ----------
    out_dir : path
    identities : sequence of Identity
        Must hold one ``planner``; bridges get ``bridge-{user}.json5``.
    dictionary_path : str, optional
        The dictionary's path as written into the router/server configs (default: the
        absolute path of ``out_dir/users.txt``; ``/etc/meshdmp/zenoh/users.txt`` in Docker).
    example : bool
        Say in every file that the passwords are examples.
    tls : bool
        Mutual TLS in every config (:func:`tls_section`; default). Off: user/password only.
    tls_path : str, optional
        The certificates' directory as the configs name it (default: the absolute path of
        ``out_dir/tls``; ``/etc/meshdmp/zenoh/tls`` in Docker).
    hosts : sequence of str
        Host names / addresses clients reach the router or a standalone server by, beyond
        loopback and the names ``router`` and ``server``.
    days : int
        Lifetime of new identity certificates.
    renew_certificates : bool
        Re-issue every identity certificate (the CA in ``out_dir/tls`` is kept).
    write_certificates : bool
        Write the CA and certificates into ``out_dir/tls`` (default); off: only the configs
        that name them (as ``docker/zenoh/`` is shipped).

    Returns
    -------
    list of Path
        The files written. Passwords and private keys are readable by the owner only (the
        configs and dictionary by everyone with ``example=True``, so a container user can
        read a bind-mounted example); certificates are public.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    planners = [i for i in identities if i.role == "planner"]
    if len(planners) != 1:
        raise ConfigError(f"a deployment needs exactly one planner identity, got "
                          f"{len(planners)}")
    taken = sorted({i.user for i in identities} & {*LISTENERS, "ca"})
    if tls and taken:
        raise ConfigError(f"user name(s) {', '.join(taken)} would share a certificate file "
                          f"with the {'/'.join(LISTENERS)} listeners or the CA: choose another")
    dict_file = dictionary_path or str((out / "users.txt").resolve())
    tls_dir = (tls_path or str((out / "tls").resolve())).rstrip("/") if tls else None
    note = ("EXAMPLE PASSWORDS: regenerate before use beyond one machine: "
            "python -m meshdmp.server.acl DIR" if example else "keep this file secret")
    header = (f"// MeshDMP zenoh configuration, written by `python -m meshdmp.server.acl` "
              f"(see server/acl.py, docker/README.md).\n// {note}\n")
    files: dict[str, Any] = {
        "router.json5": router_config(identities, dict_file, tls_dir),
        "server.json5": session_config(planners[0], tls_dir=tls_dir),
        "server-standalone.json5": standalone_server_config(identities, planners[0],
                                                            dict_file, tls_dir),
    }
    for ident in identities:
        if ident.role in ("admin", "operator"):
            files[f"{ident.user}.json5"] = session_config(ident, tls_dir=tls_dir)
        elif ident.role == "bridge":
            files[f"bridge-{ident.user}.json5"] = session_config(ident, tls_dir=tls_dir)
    mode = 0o644 if example else 0o600
    written = [out / "users.txt"]
    _write(written[0], dictionary(identities), mode)
    for name, conf in files.items():
        path = out / name
        _write(path, header + _dumps(conf) + "\n", mode)
        written.append(path)
    if tls and write_certificates:
        written += certificates.write_certificates(
            out / "tls", [i.user for i in identities], listeners=LISTENERS, hosts=hosts,
            days=days, renew=renew_certificates)
    return written


def _dumps(obj: Any, indent: str = "") -> str:
    """JSON with one item per line, except lists of strings (kept on one line)."""
    inner = indent + "  "
    if isinstance(obj, dict):
        items = [f"{inner}{json.dumps(k)}: {_dumps(v, inner)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + f"\n{indent}}}" if items else "{}"
    if isinstance(obj, list) and not all(isinstance(x, str) for x in obj):
        items = [f"{inner}{_dumps(v, inner)}" for v in obj]
        return "[\n" + ",\n".join(items) + f"\n{indent}]" if items else "[]"
    return json.dumps(obj)


def _write(path: Path, text: str, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.chmod(path, mode)


def main(argv: list[str] | None = None) -> int:
    """``python -m meshdmp.server.acl OUT_DIR [--bridge ID ...]``."""
    p = argparse.ArgumentParser(
        prog="python -m meshdmp.server.acl",
        description="Write the zenoh configuration of a MeshDMP deployment with access "
        "control and mutual TLS: a user:password dictionary, a CA and one certificate and key "
        "per identity (OUT_DIR/tls: router, server, admin, operator, planner, one per "
        "bridge), the router's (or a standalone server's) config with authentication, TLS "
        "and ACL (default deny), and one client config per identity. Use tls/ endpoints "
        "(--listen tls/0.0.0.0:7447, --connect tls/HOST:7447).")
    p.add_argument("out_dir", help="directory to write (created if missing)")
    p.add_argument("--bridge", action="append", metavar="STREAM_ID",
                   help="a bridge identity following stream STREAM_ID (user = STREAM_ID; "
                   "repeatable; default robot1)")
    p.add_argument("--dictionary-path", metavar="PATH",
                   help="path of users.txt as the router will see it (default: its absolute "
                   "path here; /etc/meshdmp/zenoh/users.txt in the Docker images)")
    p.add_argument("--keep-passwords", action="store_true",
                   help="reuse the passwords of OUT_DIR/users.txt for users that exist there")
    p.add_argument("--example", action="store_true",
                   help="passwords 'change-me-USER' (for documentation and tests only)")
    p.add_argument("--tls-path", metavar="PATH",
                   help="directory of the certificates as the sessions will see it (default: "
                   "the absolute path of OUT_DIR/tls; /etc/meshdmp/zenoh/tls in the Docker "
                   "images)")
    p.add_argument("--host", action="append", default=[], metavar="NAME",
                   help="a host name or address clients reach the router or a standalone "
                   "server by (repeatable; its certificate always names localhost, "
                   "127.0.0.1, ::1, router and server)")
    p.add_argument("--days", type=int, default=certificates.DEFAULT_DAYS,
                   help=f"lifetime of new certificates (default {certificates.DEFAULT_DAYS})")
    p.add_argument("--renew-certificates", action="store_true",
                   help="re-issue every identity certificate (keeps OUT_DIR/tls/ca.pem and "
                   "its key; existing certificates are kept otherwise)")
    p.add_argument("--no-certificates", action="store_true",
                   help="write the configs only (they name OUT_DIR/tls or --tls-path); "
                   "nothing in OUT_DIR/tls")
    p.add_argument("--no-tls", action="store_true",
                   help="user/password without TLS (plain tcp/: on loopback or a trusted "
                   "network only; off loopback the commands then need --insecure)")
    args = p.parse_args(argv)
    try:
        kept = {}
        old = Path(args.out_dir) / "users.txt"
        if args.keep_passwords and old.exists():
            kept = read_dictionary(old)
        idents = default_identities(bridges=args.bridge or ["robot1"], example=args.example,
                                    passwords=kept)
        if args.days < 1:
            raise ConfigError(f"--days {args.days}: give at least 1")
        files = write_deployment(args.out_dir, idents, dictionary_path=args.dictionary_path,
                                 example=args.example, tls=not args.no_tls,
                                 tls_path=args.tls_path, hosts=args.host, days=args.days,
                                 renew_certificates=args.renew_certificates,
                                 write_certificates=not args.no_certificates)
    except ConfigError as exc:
        print(f"meshdmp acl: error: {exc}", file=sys.stderr)
        return 1
    for f in files:
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
