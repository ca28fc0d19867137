"""Skill storage in SQLite (stdlib), so fitted skills survive a server restart.

One table; a skill's parameters are stored as the JSON of ``MeshDMP.to_dict()``.
Each operation opens its own connection (WAL mode, busy timeout), so the store can
be used from several threads and several server processes sharing one file.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
import uuid
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from meshdmp.errors import NotFoundError

_SCHEMA = """
CREATE TABLE IF NOT EXISTS skills (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    mesh        TEXT NOT NULL,
    created_ns  INTEGER NOT NULL,
    rmse        REAL,
    period      REAL,
    n_basis     INTEGER,
    params      TEXT NOT NULL
)
"""


@dataclass(frozen=True)
class SkillRecord:
    """Summary of a stored skill (what ``skills list`` returns)."""

    id: str
    name: str
    mesh: str
    created_ns: int
    rmse: float | None
    period: float | None
    n_basis: int | None

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def new_skill_id() -> str:
    """A fresh skill id, ``sk_`` + 16 hex digits."""
    return "sk_" + uuid.uuid4().hex[:16]


class SkillStore:
    """Skills in an SQLite file (``":memory:"`` is refused: it would not survive anything).

    Parameters
    ----------
    path : str or Path
        Database file; created with its parent directory if missing.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._local = threading.local()
        if str(path) == ":memory:":
            raise ValueError("SkillStore needs a file path (skills must survive a restart)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with closing(self._connect()) as con, con:
            con.execute("PRAGMA journal_mode=WAL")
            con.execute(_SCHEMA)

    def _connect(self) -> sqlite3.Connection:
        con = sqlite3.connect(self.path, timeout=10.0)
        con.execute("PRAGMA busy_timeout = 10000")
        return con

    def _reader(self) -> sqlite3.Connection:
        """This thread's read connection, opened once (opening one costs more than the
        look-up a plan makes; in autocommit mode every SELECT sees the latest commit, also
        another process's)."""
        con: sqlite3.Connection | None = getattr(self._local, "con", None)
        if con is None or self._local.pid != os.getpid():
            con = self._local.con = self._connect()
            self._local.pid = os.getpid()
        return con

    def add(self, params: dict[str, Any], *, mesh: str, name: str | None = None,
            rmse: float | None = None, period: float | None = None,
            n_basis: int | None = None, skill_id: str | None = None) -> SkillRecord:
        """Store a skill's parameters; returns its record (with a new id unless given)."""
        rec = SkillRecord(id=skill_id or new_skill_id(), name=name or "", mesh=mesh,
                          created_ns=time.time_ns(), rmse=rmse, period=period,
                          n_basis=n_basis)
        text = json.dumps(params, separators=(",", ":"))
        with closing(self._connect()) as con, con:
            con.execute("INSERT INTO skills VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                        (rec.id, rec.name, rec.mesh, rec.created_ns, rec.rmse, rec.period,
                         rec.n_basis, text))
        return rec

    def list(self) -> list[SkillRecord]:
        """Every stored skill, oldest first."""
        with closing(self._connect()) as con:
            rows = con.execute("SELECT id, name, mesh, created_ns, rmse, period, n_basis "
                               "FROM skills ORDER BY created_ns, id").fetchall()
        return [SkillRecord(*row) for row in rows]

    def get(self, skill_id: str) -> tuple[SkillRecord, dict[str, Any]]:
        """A skill's record and parameters.

        Raises
        ------
        NotFoundError
            No skill with that id.
        """
        with closing(self._connect()) as con:
            row = con.execute("SELECT id, name, mesh, created_ns, rmse, period, n_basis, "
                              "params FROM skills WHERE id = ?", (skill_id,)).fetchone()
        if row is None:
            raise NotFoundError(f"no skill {skill_id!r} in {self.path.name}; list the stored "
                                "skills with `meshdmp skills`, or fit one first")
        return SkillRecord(*row[:7]), json.loads(row[7])

    def exists(self, skill_id: str) -> bool:
        """Whether a skill with that id is stored (cheap: no parameters read)."""
        return self._reader().execute("SELECT 1 FROM skills WHERE id = ?",
                                      (skill_id,)).fetchone() is not None

    def delete(self, skill_id: str) -> SkillRecord:
        """Delete a skill; returns the record that was deleted (NotFoundError if absent)."""
        rec, _ = self.get(skill_id)
        with closing(self._connect()) as con, con:
            con.execute("DELETE FROM skills WHERE id = ?", (skill_id,))
        return rec

    def __len__(self) -> int:
        with closing(self._connect()) as con:
            return int(con.execute("SELECT COUNT(*) FROM skills").fetchone()[0])
