"""TLS of the zenoh links: the certificate files a session names, checked before it opens,
and a diagnosis when a TLS peer cannot be reached.

zenoh (rustls) reports a bad certificate as a link that does not come up: a client sees
"unable to connect", a peer sees no reply at all. So the files are checked here first
(:func:`check_tls_files`, called by :func:`meshdmp.protocol.zconfig.open_session`), each
error naming the file and its config key: missing or unreadable, not a PEM certificate or
key, not yet valid or expired, not signed by the configured CA, a key that is not the
certificate's. When a session still finds nobody, :func:`diagnose_tls` performs a TLS
handshake of its own with the same files against each ``tls/`` endpoint and says which peer
refused what (its certificate expired or signed by another CA, or ours refused by it).
"""

from __future__ import annotations

import datetime as dt
import json
import re
import socket
import ssl
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from meshdmp.errors import ConfigError

#: zenoh link protocols that encrypt and authenticate
SECURE_PROTOCOLS = ("tls", "quic")
#: a certificate that expires sooner than this is warned about
EXPIRY_WARNING = dt.timedelta(days=14)
_KEY = "transport/link/tls/"


def is_secure(endpoint: str) -> bool:
    """Whether a zenoh endpoint's link is encrypted and authenticated (``tls/``, ``quic/``)."""
    return endpoint.partition("/")[0] in SECURE_PROTOCOLS


def tls_settings(conf: Any) -> dict[str, Any]:
    """The ``transport/link/tls`` section of a ``zenoh.Config`` (unset keys: None)."""
    out = json.loads(conf.get_json("transport/link/tls"))
    return out if isinstance(out, dict) else {}


def endpoints(conf: Any) -> tuple[list[str], list[str]]:
    """``(listen, connect)`` endpoints of a ``zenoh.Config`` (a session in client mode
    listens nowhere)."""
    mode = json.loads(conf.get_json("mode"))

    def get(key: str) -> list[str]:
        eps = json.loads(conf.get_json(key))
        if isinstance(eps, dict):  # zenoh's per-mode form
            eps = eps.get(mode, [])
        return list(eps or [])

    listen = [] if mode == "client" else get("listen/endpoints")
    return listen, get("connect/endpoints")


def _read(path: str, key: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read the TLS file {path} ({_KEY}{key}): "
                          f"{exc.strerror or exc}; write the deployment's certificates "
                          "with `python -m meshdmp.server.acl DIR`") from None


def _certificate(path: str, key: str) -> Any:
    from cryptography import x509

    data = _read(path, key)
    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError as exc:
        raise ConfigError(f"{path} ({_KEY}{key}) is not a PEM certificate: {exc}") from None


def _common_name(cert: Any) -> str:
    from cryptography.x509.oid import NameOID

    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else cert.subject.rfc4514_string()


def _check_dates(cert: Any, path: str, key: str, now: dt.datetime,
                 warnings: list[str]) -> None:
    cn = _common_name(cert)
    start, end = cert.not_valid_before_utc, cert.not_valid_after_utc
    renew = ("issue a new one: `python -m meshdmp.server.acl DIR --renew-certificates` "
             "(keeps the CA and the passwords)")
    if now < start:
        raise ConfigError(f"certificate {path} ({_KEY}{key}, CN={cn}) is not valid before "
                          f"{start:%Y-%m-%d %H:%M} UTC (now {now:%Y-%m-%d %H:%M} UTC): check "
                          f"this machine's clock, or {renew}")
    if now > end:
        raise ConfigError(f"certificate {path} ({_KEY}{key}, CN={cn}) expired on "
                          f"{end:%Y-%m-%d %H:%M} UTC: every peer would refuse it; {renew}")
    if end - now < EXPIRY_WARNING:
        warnings.append(f"certificate {path} (CN={cn}) expires on {end:%Y-%m-%d %H:%M} UTC; "
                        f"{renew}")


def _check_pair(cert_path: str, key_path: str, which: str, ca: Any, ca_path: str | None,
                now: dt.datetime, warnings: list[str]) -> None:
    from cryptography.hazmat.primitives import serialization

    cert_key, key_key = f"{which}_certificate", f"{which}_private_key"
    cert = _certificate(cert_path, cert_key)
    _check_dates(cert, cert_path, cert_key, now, warnings)
    if ca is not None:
        try:
            cert.verify_directly_issued_by(ca)
        except Exception as exc:  # ValueError, TypeError, InvalidSignature
            raise ConfigError(
                f"certificate {cert_path} ({_KEY}{cert_key}, CN={_common_name(cert)}, issued "
                f"by {cert.issuer.rfc4514_string()}) is not signed by the CA {ca_path} "
                f"({_KEY}root_ca_certificate, {ca.subject.rfc4514_string()}): peers that "
                f"trust that CA would refuse it ({type(exc).__name__}). Use the certificate "
                "and CA of one deployment (the same `python -m meshdmp.server.acl DIR`)"
            ) from None
    data = _read(key_path, key_key)
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{key_path} ({_KEY}{key_key}) is not an unencrypted PEM private "
                          f"key: {exc}") from None
    raw = serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
    if key.public_key().public_bytes(*raw) != cert.public_key().public_bytes(*raw):
        raise ConfigError(f"private key {key_path} ({_KEY}{key_key}) does not belong to the "
                          f"certificate {cert_path} ({_KEY}{cert_key}, "
                          f"CN={_common_name(cert)})")


def check_tls_files(conf: Any, *, now: dt.datetime | None = None) -> list[str]:
    """Check the certificate files a session will use, before zenoh opens it.

    Only what the session's ``tls/`` (or ``quic/``) endpoints need is checked: listening,
    the listener's certificate and key (and, with ``enable_mtls``, the CA it verifies
    clients against); connecting, the CA it verifies the peer against and, with
    ``enable_mtls``, its own certificate and key. Each must be readable, parse, be valid now,
    be signed by the CA (when one is configured), and each key must be its certificate's.

    Parameters
    ----------
    conf : zenoh.Config
    now : datetime, optional
        The time to check against (default: now, UTC).

    Returns
    -------
    list of str
        Warnings (a certificate that expires within :data:`EXPIRY_WARNING`).

    Raises
    ------
    ConfigError
        What is wrong, naming the file and its config key.
    """
    listen, connect = endpoints(conf)
    listening = any(is_secure(e) for e in listen)
    connecting = any(is_secure(e) for e in connect)
    if not (listening or connecting):
        return []
    now = now or dt.datetime.now(dt.timezone.utc)
    t = tls_settings(conf)
    mtls = bool(t.get("enable_mtls"))
    warnings: list[str] = []
    ca_path = t.get("root_ca_certificate")
    ca = None
    if ca_path:
        ca = _certificate(ca_path, "root_ca_certificate")
        _check_dates(ca, ca_path, "root_ca_certificate", now, warnings)
    elif listening and mtls:
        raise ConfigError(f"listening on tls/ with {_KEY}enable_mtls needs "
                          f"{_KEY}root_ca_certificate (the CA client certificates must be "
                          "signed by)")
    for which, needed in (("listen", listening), ("connect", connecting and mtls)):
        if not needed:
            continue
        cert_path, key_path = t.get(f"{which}_certificate"), t.get(f"{which}_private_key")
        if not cert_path or not key_path:
            why = ("listening on tls/" if which == "listen" else
                   f"connecting over tls/ with {_KEY}enable_mtls (the peer asks for it)")
            raise ConfigError(f"{why} needs {_KEY}{which}_certificate and "
                              f"{_KEY}{which}_private_key; `python -m meshdmp.server.acl DIR` "
                              "writes configs with them")
        _check_pair(cert_path, key_path, which, ca, ca_path, now, warnings)
    return warnings


def _host_port(endpoint: str) -> tuple[str, int] | None:
    address = re.split(r"[?#]", endpoint.partition("/")[2], maxsplit=1)[0]
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def _alert(exc: ssl.SSLError) -> str:
    reason = (exc.reason or str(exc)).lower().replace("_", " ")
    return reason.removeprefix("tlsv1 alert ").removeprefix("sslv3 alert ").removeprefix(
        "tlsv13 alert ")


def diagnose_tls(endpoint: str, settings: dict[str, Any], timeout: float = 2.0) -> str | None:
    """A TLS handshake with the session's files against one ``tls/`` endpoint: what goes
    wrong, naming the peer and the file (None: TLS is not the problem, or it is not TLS)."""
    if not endpoint.startswith("tls/"):
        return None
    hp = _host_port(endpoint)
    if hp is None:
        return None
    host, port = hp
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ca = settings.get("root_ca_certificate")
    ctx.check_hostname = bool(settings.get("verify_name_on_connect", True))
    try:
        if ca:
            ctx.load_verify_locations(cafile=ca)
        else:
            ctx.load_default_certs()
        cert, key = settings.get("connect_certificate"), settings.get("connect_private_key")
        if cert and key and settings.get("enable_mtls"):
            ctx.load_cert_chain(cert, key)
    except (OSError, ssl.SSLError) as exc:
        return f"cannot load this session's TLS files: {exc}"
    ours = settings.get("connect_certificate") if settings.get("enable_mtls") else None
    try:
        with socket.create_connection((host, port), timeout=timeout) as raw, \
                ctx.wrap_socket(raw, server_hostname=host) as tls:
            tls.settimeout(0.5)
            try:  # TLS 1.3: the peer judges our certificate after the handshake
                tls.recv(1)
            except (TimeoutError, socket.timeout):
                return None
            except ssl.SSLError as exc:
                if ours:
                    return (f"the peer at {endpoint} refused this session's certificate "
                            f"{ours} ({_alert(exc)}): it is expired, or not signed by the "
                            "CA that peer trusts")
                return (f"the peer at {endpoint} requires a client certificate "
                        f"({_alert(exc)}): set {_KEY}connect_certificate, "
                        f"connect_private_key and enable_mtls")
            return None
    except ssl.SSLCertVerificationError as exc:
        what = exc.verify_message or str(exc)
        return (f"the peer at {endpoint} presents a certificate that this session does not "
                f"accept ({what}; checked against {ca or 'the system CAs'}, "
                f"{_KEY}root_ca_certificate): the peer's certificate is expired, for another "
                "host name, or signed by another CA")
    except ssl.SSLError as exc:
        return f"the TLS handshake with {endpoint} failed: {_alert(exc)}"
    except OSError:
        return None  # nobody listens there: not a TLS problem


def diagnose(conf_or_settings: Any, connect: Sequence[str]) -> list[str]:
    """:func:`diagnose_tls` for every ``tls/`` endpoint in ``connect`` (the problems found)."""
    settings = (conf_or_settings if isinstance(conf_or_settings, dict)
                else tls_settings(conf_or_settings))
    out = []
    for ep in connect:
        msg = diagnose_tls(ep, settings)
        if msg:
            out.append(msg)
    return out
