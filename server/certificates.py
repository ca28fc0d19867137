"""The certificates of a MeshDMP deployment: one CA, one certificate and key per identity.

Every zenoh link of a deployment is TLS with mutual authentication: each side presents a
certificate signed by the deployment's CA and verifies the other's against it
(``transport/link/tls``, see :func:`meshdmp.server.acl.tls_section`). This module makes
them with ``cryptography``:

``tls/ca.pem``                 the CA's certificate: every session trusts it, and only it
``tls/ca-key.pem``             the CA's private key: signs the others; keep it off the cell
                               (needed again only to add or renew an identity)
``tls/NAME.pem``, ``NAME-key.pem``  one identity's certificate (CN = NAME) and private key

Keys are ECDSA P-256 (PKCS#8 PEM), certificates X.509 v3 with both ``serverAuth`` and
``clientAuth`` (a session may listen and connect). A listening identity (``router``,
``server``) is named in its certificate by ``localhost``, ``127.0.0.1``, ``::1``, its own
name (the Docker service name) and the host names given (``hosts``): a client that
connects to ``tls/HOST:PORT`` checks that HOST is one of them (``verify_name_on_connect``).
Private keys are written readable by their owner only (0600).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec

#: default lifetime of a certificate (the CA's: twice as long)
DEFAULT_DAYS = 365
#: the names every listening identity's certificate holds
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def _key() -> ec.EllipticCurvePrivateKey:
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _name(common_name: str) -> x509.Name:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "MeshDMP deployment"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _pem_cert(cert: x509.Certificate) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)


def _alt_names(names: Sequence[str]) -> x509.SubjectAlternativeName:
    from cryptography import x509

    out: list[x509.GeneralName] = []
    for n in dict.fromkeys(names):
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            out.append(x509.DNSName(n))
    return x509.SubjectAlternativeName(out)


def _write(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, mode)


def make_ca(common_name: str = "MeshDMP CA", *, days: int = 2 * DEFAULT_DAYS,
            not_before: dt.datetime | None = None) -> tuple[bytes, bytes]:
    """A self-signed CA: ``(certificate PEM, private key PEM)``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    key = _key()
    start = not_before or dt.datetime.now(dt.timezone.utc) - dt.timedelta(minutes=5)
    name = _name(common_name)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(start + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return _pem_cert(cert), _pem_key(key)


def make_certificate(common_name: str, ca_cert_pem: bytes, ca_key_pem: bytes, *,
                     hosts: Sequence[str] = (), days: int = DEFAULT_DAYS,
                     not_before: dt.datetime | None = None) -> tuple[bytes, bytes]:
    """An identity's certificate signed by the CA: ``(certificate PEM, private key PEM)``.

    Parameters
    ----------
    common_name : str
        The identity (zenoh user name, or ``router``/``server``); also a DNS name of the
        certificate.
    ca_cert_pem, ca_key_pem : bytes
        The CA (:func:`make_ca`).
    hosts : sequence of str
        More names (DNS names or IP addresses) a client may connect to it by.
    days : int
        Lifetime from ``not_before`` (default: 5 minutes ago).
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import ExtendedKeyUsageOID

    ca_cert = x509.load_pem_x509_certificate(ca_cert_pem)
    ca_key = serialization.load_pem_private_key(ca_key_pem, password=None)
    key = _key()
    start = not_before or dt.datetime.now(dt.timezone.utc) - dt.timedelta(minutes=5)
    cert = (x509.CertificateBuilder().subject_name(_name(common_name))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(start + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False,
                                         crl_sign=False, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=True, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(_alt_names([common_name, *hosts]), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_cert.public_key()), critical=False)  # type: ignore[arg-type]
            .sign(ca_key, hashes.SHA256()))  # type: ignore[arg-type]
    return _pem_cert(cert), _pem_key(key)


def write_certificates(tls_dir: str | os.PathLike[str], identities: Sequence[str], *,
                       listeners: Sequence[str] = ("router", "server"),
                       hosts: Sequence[str] = (), days: int = DEFAULT_DAYS,
                       renew: bool = False, key_mode: int = 0o600) -> list[Path]:
    """Write the CA and one certificate/key per identity into ``tls_dir``.

    An existing CA (``ca.pem`` + ``ca-key.pem``) is kept, so identities can be added without
    re-issuing the others; an existing identity certificate is kept unless ``renew``.

    Parameters
    ----------
    tls_dir : path
    identities : sequence of str
        Names of the connecting identities (``admin``, ``operator``, ``planner``, bridges).
    listeners : sequence of str
        Names of the listening identities: their certificates also hold
        :data:`LOOPBACK_NAMES` and ``hosts``.
    hosts : sequence of str
        Host names / addresses clients reach the listeners by (beyond loopback and the
        listener's own name).
    days : int
        Lifetime of the new identity certificates.
    renew : bool
        Re-issue every identity certificate (the CA stays).
    key_mode : int
        File mode of the private keys (certificates: 0644, they are public).

    Returns
    -------
    list of Path
        The files written (kept files are not listed).
    """
    out = Path(tls_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    ca_path, ca_key_path = out / "ca.pem", out / "ca-key.pem"
    if ca_path.exists() and ca_key_path.exists():
        ca_cert, ca_key = ca_path.read_bytes(), ca_key_path.read_bytes()
    else:
        ca_cert, ca_key = make_ca(days=max(2 * DEFAULT_DAYS, 2 * days))
        _write(ca_key_path, ca_key, key_mode)
        _write(ca_path, ca_cert, 0o644)
        written += [ca_path, ca_key_path]
        renew = True  # certificates of another CA are worthless now
    for name in [*listeners, *identities]:
        cert_path, key_path = out / f"{name}.pem", out / f"{name}-key.pem"
        if cert_path.exists() and key_path.exists() and not renew:
            continue
        names = [*LOOPBACK_NAMES, *hosts] if name in listeners else []
        cert, key = make_certificate(name, ca_cert, ca_key, hosts=names, days=days)
        _write(key_path, key, key_mode)
        _write(cert_path, cert, 0o644)
        written += [cert_path, key_path]
    return written
