"""A real PostgreSQL server for the tests: Debian's ``postgresql`` binaries, a cluster made
with ``initdb`` in a temporary directory and run with ``pg_ctl`` on a free loopback port
(its socket in the same directory), stopped afterwards.

The cluster is what a cell would run: password authentication (SCRAM) over TLS only
(``hostssl`` in ``pg_hba.conf``; a test CA signs the server's certificate for 127.0.0.1), so
every test that uses it also checks the server's ``[database]`` password and TLS settings.
``initdb`` refuses to run as root: as root, the cluster runs as the ``postgres`` user.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import tempfile
import time
import uuid
from pathlib import Path

from meshdmp.server.process import free_port

#: what a test says when the binaries are missing
HOW_TO_GET = ("PostgreSQL server binaries not found (looked for initdb in "
              "/usr/lib/postgresql/*/bin and on PATH): `make postgresql` installs Debian's "
              "postgresql when run as root (`sudo apt-get install postgresql` otherwise); "
              "MESHDMP_PG_BIN=DIR names another folder holding initdb and pg_ctl")


def find_bin() -> Path | None:
    """The folder with ``initdb`` and ``pg_ctl`` (newest Debian version first)."""
    given = os.environ.get("MESHDMP_PG_BIN")
    if given:
        return Path(given) if (Path(given) / "initdb").exists() else None
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"),
                   key=lambda p: int(Path(p).parts[-3]) if Path(p).parts[-3].isdigit() else 0)
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


class Cluster:
    """One running PostgreSQL cluster (``start()``/``stop()`` may be called again: the
    outage tests stop and restart it)."""

    USER = "meshdmp"

    def __init__(self, bindir: Path) -> None:
        self.bindir = bindir
        self.dir = Path(tempfile.mkdtemp(prefix="meshdmp-pg-"))
        self.data = self.dir / "data"
        self.port = free_port()
        self.password = uuid.uuid4().hex
        self.password_file = self.dir / "password"
        self.password_file.write_text(self.password + "\n")
        self.ca = self.dir / "ca.crt"
        self.log = self.dir / "postgres.log"
        self._as: list[str] = []
        if os.geteuid() == 0:  # initdb refuses root: run the cluster as `postgres`
            self._as = ["runuser", "-u", "postgres", "--"]
        self._make_certificates()
        pwfile = self.dir / "initdb-password"
        pwfile.write_text(self.password + "\n")
        if self._as:
            shutil.chown(self.dir, "postgres")
            shutil.chown(pwfile, "postgres")
        self._run([str(bindir / "initdb"), "-D", str(self.data), "-U", self.USER,
                   f"--pwfile={pwfile}", "-A", "scram-sha-256", "--auth-local=trust",
                   "--no-sync", "-E", "UTF8"])
        pwfile.unlink()
        # TLS only on TCP: a client that does not ask for it is refused
        hba = self.data / "pg_hba.conf"
        hba.write_text("local all all trust\n"
                       "hostssl all all 127.0.0.1/32 scram-sha-256\n")
        if self._as:
            shutil.chown(hba, "postgres")

    def _run(self, cmd: list[str]) -> None:
        proc = subprocess.run(self._as + cmd, capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): "
                               f"{proc.stderr.strip() or proc.stdout.strip()}")

    def _make_certificates(self) -> None:
        """A test CA and the server's certificate for 127.0.0.1 (EC keys: fast)."""
        d, ec = self.dir, ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1"]
        subprocess.run(["openssl", "req", "-x509", *ec, "-nodes", "-keyout", d / "ca.key",
                        "-out", self.ca, "-days", "2", "-subj", "/CN=meshdmp-test-ca"],
                       check=True, capture_output=True)
        subprocess.run(["openssl", "req", *ec, "-nodes", "-keyout", d / "server.key",
                        "-out", d / "server.csr", "-subj", "/CN=127.0.0.1"],
                       check=True, capture_output=True)
        (d / "san.ext").write_text("subjectAltName=IP:127.0.0.1\n")
        subprocess.run(["openssl", "x509", "-req", "-in", d / "server.csr", "-CA", self.ca,
                        "-CAkey", d / "ca.key", "-CAcreateserial", "-out", d / "server.crt",
                        "-days", "2", "-extfile", d / "san.ext"],
                       check=True, capture_output=True)
        os.chmod(d / "server.key", 0o600)
        if os.geteuid() == 0:
            for name in ("server.key", "server.crt"):
                shutil.chown(d / name, "postgres")

    def start(self) -> float:
        """Start the server (waits until it accepts connections); seconds it took."""
        t0 = time.monotonic()
        opts = (f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c ssl=on "
                f"-c ssl_cert_file={self.dir / 'server.crt'} "
                f"-c ssl_key_file={self.dir / 'server.key'} -c fsync=off "
                "-c synchronous_commit=off -c full_page_writes=off -c max_connections=200")
        self._run([str(self.bindir / "pg_ctl"), "-D", str(self.data), "-l", str(self.log),
                   "-w", "-t", "60", "-o", opts, "start"])
        return time.monotonic() - t0

    def stop(self) -> None:
        """Stop the server at once (``-m fast``: open connections are cut)."""
        self._run([str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", "fast", "-w",
                   "stop"])

    def url(self, database: str = "postgres") -> str:
        """The URL of one database (no password: the tests pass ``password_file``)."""
        return f"postgresql://{self.USER}@127.0.0.1:{self.port}/{database}"

    def options(self) -> dict[str, str]:
        """The ``[database]`` settings that reach it: the password file, TLS verified."""
        return {"password_file": str(self.password_file), "sslmode": "verify-full",
                "sslrootcert": str(self.ca)}

    def toml(self, database: str) -> str:
        """A server config's ``[server] skills_db`` and ``[database]`` for ``database``."""
        opts = "\n".join(f'{k} = "{v}"' for k, v in self.options().items())
        return f'[server]\nskills_db = "{self.url(database)}"\n\n[database]\n{opts}\n'

    def create_database(self, prefix: str = "t") -> str:
        """A new empty database; its name."""
        name = f"{prefix}_{uuid.uuid4().hex[:10]}"
        self._run([str(self.bindir / "psql"), "-h", str(self.dir), "-p", str(self.port),
                   "-U", self.USER, "-d", "postgres", "-q", "-c", f"CREATE DATABASE {name}"])
        return name

    def close(self) -> None:
        try:
            self.stop()
        except Exception:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)
