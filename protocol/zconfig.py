"""Zenoh session configuration shared by the server, the client and the bridge.

Defaults are safe for one machine: peer mode on ``tcp/127.0.0.1:7447`` with
multicast scouting off, so nothing is discovered or exposed beyond loopback
unless you say so. A zenoh JSON5 file (access control, TLS, user/password) can
be given as the base; explicit arguments override its mode and endpoints.
Access control (ACL) is enforced where sessions are accepted; a session in
``client`` mode never applies one (see :func:`make_config` and
``meshdmp.server.acl``).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import os
import re
from collections.abc import Sequence
from typing import Any

#: where ``meshdmp serve`` listens and clients connect by default
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MODES = ("peer", "client", "router")
log = logging.getLogger("meshdmp.zenoh")


def make_config(*, mode: str | None = "peer", connect: Sequence[str] | None = None,
                listen: Sequence[str] | None = None, multicast: bool | None = False,
                config_file: str | os.PathLike[str] | None = None,
                extra: dict[str, Any] | None = None) -> Any:
    """Build a ``zenoh.Config``.

    Parameters
    ----------
    mode : {"peer", "client", "router"} or None
        Session mode; None keeps the config file's (or zenoh's) default.
    connect, listen : sequence of str, optional
        Zenoh endpoints such as ``"tcp/127.0.0.1:7447"``; None keeps the file's.
    multicast : bool or None
        Multicast scouting (off by default: peers meet only through endpoints).
    config_file : path, optional
        A zenoh JSON5 configuration used as the base (ACL, TLS, authentication, ...).
    extra : dict, optional
        More settings as ``{"json/path": value}`` (e.g. ``{"transport/link/tx/lease": 1000}``).

    Notes
    -----
    In ``client`` mode the file's ``access_control`` is switched off (unless ``extra`` sets
    ``access_control/enabled``): the ACL is enforced by the node that accepts the session.
    """
    import zenoh

    from meshdmp.errors import MeshDMPError

    if config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except Exception as exc:  # zenoh raises its own error type
            raise MeshDMPError(f"cannot read zenoh config {config_file}: {exc}") from None
    else:
        conf = zenoh.Config()
    settings: dict[str, Any] = {}
    if mode is not None:
        if mode not in MODES:
            raise MeshDMPError(f"zenoh mode {mode!r} is not one of {', '.join(MODES)}")
        settings["mode"] = mode
    if connect is not None:
        settings["connect/endpoints"] = list(connect)
    if listen is not None:
        settings["listen/endpoints"] = list(listen)
    if multicast is not None:
        settings["scouting/multicast/enabled"] = bool(multicast)
    settings.update(extra or {})
    for key, value in settings.items():
        try:
            conf.insert_json5(key, json.dumps(value))
        except Exception as exc:
            raise MeshDMPError(f"bad zenoh setting {key} = {value!r}: {exc}") from None
    if json.loads(conf.get_json("mode")) == "client" and "access_control/enabled" not in settings:
        # zenoh's user/password authentication is one-way (the connecting side proves who
        # it is), so in a client session its own router is anonymous and a "deny" ACL
        # would refuse the router's traffic: access control belongs to the accepting node
        # (router or listening server). A server's streamer process and a server behind a
        # router reuse the server's config file in client mode.
        conf.insert_json5("access_control/enabled", "false")
    return conf


def client_config(connect: Sequence[str] | None = None, *, mode: str = "peer",
                  config_file: str | os.PathLike[str] | None = None,
                  multicast: bool = False) -> Any:
    """Config of a client session: connect to ``connect`` (default :data:`DEFAULT_ENDPOINT`),
    listen nowhere."""
    return make_config(mode=mode, connect=list(connect or [DEFAULT_ENDPOINT]),
                       listen=[] if mode != "router" else None, multicast=multicast,
                       config_file=config_file)


def open_session(conf: Any) -> Any:
    """``zenoh.open(conf)`` with an error that says what to check.

    The certificate files of its ``tls/`` endpoints are checked first
    (:func:`meshdmp.protocol.tls.check_tls_files`: the error names the file); when a client
    cannot connect over TLS, a handshake of its own says which peer refused what.
    """
    import zenoh

    from meshdmp.errors import MeshDMPError
    from meshdmp.protocol import tls

    for warning in tls.check_tls_files(conf):
        log.warning("%s", warning)
    try:
        return zenoh.open(conf)
    except Exception as exc:
        problems = tls.diagnose(conf, tls.endpoints(conf)[1])
        if problems:
            raise MeshDMPError(f"cannot open a zenoh session: {'; '.join(problems)}") from None
        raise MeshDMPError(f"cannot open a zenoh session: {exc}; check the endpoints "
                           "(is the port already in use? is the address right?), the TLS "
                           "certificates and, if the router requires authentication, this "
                           "session's user and password (--zenoh-config)") from None


def is_loopback(endpoint: str) -> bool:
    """Whether a zenoh endpoint (``proto/address[?metadata][#config]``) reaches this machine
    only: a loopback address, ``localhost`` or a Unix socket. A host name is not resolved
    (it may name any interface) and counts as not loopback."""
    proto, sep, address = endpoint.partition("/")
    if not sep:
        return False
    if proto.startswith("unixsock") or proto == "unixpipe":
        return True
    address = re.split(r"[?#]", address, maxsplit=1)[0]
    host = address.rsplit(":", 1)[0] if ":" in address else address
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_link_security(conf: Any, command: str, insecure: bool) -> str | None:
    """Refuse plain (unencrypted) links off this machine.

    A ``tcp/`` or ``udp/`` link to or from another host carries every key expression and
    set-point in the clear, and nothing protects them: anyone on the path can read the
    motion and alter a set-point in flight. Such an endpoint needs ``insecure``.

    Parameters
    ----------
    conf : zenoh.Config
        The session's configuration (nothing is opened).
    command : str
        The command, for the messages (``"serve"``, ``"router"``, ``"bridge"``, ``"gui"``).
    insecure : bool
        ``--insecure``: go on anyway.

    Returns
    -------
    str or None
        The warning to print when ``insecure`` let a plain link off loopback through;
        None when every link is TLS or loopback.

    Raises
    ------
    ConfigError
        A plain endpoint off loopback, and not ``insecure``.
    """
    from meshdmp.errors import ConfigError
    from meshdmp.protocol import tls

    listen, connect = tls.endpoints(conf)
    plain = [e for e in (*listen, *connect) if not tls.is_secure(e) and not is_loopback(e)]
    if not plain:
        return None
    if not insecure:
        raise ConfigError(
            f"refusing plain links off this machine ({', '.join(plain)}): over tcp/ the "
            "set-points travel unencrypted and unauthenticated, and anyone on the network "
            "can read them and alter them in flight (the robot would execute the change). "
            "Use tls/ endpoints with the certificates `python -m meshdmp.server.acl DIR` "
            "writes (--zenoh-config DIR/...), or stay on loopback, or pass --insecure on a "
            "network you trust")
    return (f"meshdmp {command}: WARNING: plain links off this machine ({', '.join(plain)}, "
            "--insecure): set-points travel unencrypted and unauthenticated and can be "
            "read and altered in flight")
