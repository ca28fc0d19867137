"""Salvaging a recording whose writer died: every complete chunk of ``NAME.mcap.part`` into
a valid, indexed ``NAME.mcap``.

A writer (:class:`meshdmp.protocol.recording.Recorder`) holds an exclusive ``flock`` on its
``.part`` file while it writes; the kernel drops the lock when the process dies (even by
SIGKILL), so a ``.part`` that can be locked is a leftover (:func:`salvage_leftovers`). The
leftover is read linearly (:func:`meshdmp.protocol.recording_reader.read_linear`) and its
schemas, channels, attachments, metadata and messages are written again, with the summary
and indexes a finished file has.
"""

from __future__ import annotations

import dataclasses
import fcntl
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .recording_reader import read_linear

__all__ = ["SalvageResult", "salvage", "salvage_leftovers", "set_aside"]


@dataclass(frozen=True)
class SalvageResult:
    """Outcome of :func:`salvage`."""

    part: Path
    output: Path | None
    messages: int
    error: str | None


def _salvaged_name(part: Path) -> Path:
    name = part.name[: -len(".part")] if part.name.endswith(".part") else part.name + ".mcap"
    out = part.with_name(name)
    if out.exists():
        stem = name[: -len(".mcap")] if name.endswith(".mcap") else name
        i = 1
        while (out := part.with_name(f"{stem}.salvaged-{i}.mcap")).exists():
            i += 1
    return out


def salvage(part: str | os.PathLike[str], output: str | os.PathLike[str] | None = None, *,
            remove: bool = True) -> SalvageResult:
    """Recover every complete chunk of a truncated MCAP file into a valid, indexed file.

    Parameters
    ----------
    part : path
        The leftover (typically ``NAME.mcap.part``).
    output : path, optional
        Default: ``NAME.mcap`` (or ``NAME.salvaged-N.mcap`` if that exists).
    remove : bool
        Delete ``part`` after a successful salvage.
    """
    from mcap.writer import CompressionType, Writer

    part = Path(part)
    rec = read_linear(part)
    if not rec.messages and not rec.attachments:
        if remove:
            part.unlink(missing_ok=True)
        return SalvageResult(part, None, 0, rec.error or "nothing to recover")
    out = Path(output) if output is not None else _salvaged_name(part)
    tmp = out.with_name(out.name + ".salvage-tmp")
    with open(tmp, "wb") as f:
        w: Any = Writer(f, chunk_size=256 * 1024, compression=CompressionType.NONE)  # untyped
        w.start(profile="", library="meshdmp salvage")
        sid_map = {sid: w.register_schema(n, e, d) for sid, (n, e, d) in rec.schemas.items()}
        cid_map = {}
        for cid, (topic, enc, sid) in rec.channels.items():
            cid_map[cid] = w.register_channel(topic, enc, sid_map.get(sid, 0))
        for n, m, d in rec.attachments:
            w.add_attachment(0, 0, n, m, d)
        for n, meta in rec.metadata:
            w.add_metadata(n, meta)
        for seq, (cid, log, pub, data) in enumerate(rec.messages):
            if cid in cid_map:
                w.add_message(cid_map[cid], log, data, pub, seq)
        w.finish()
    os.replace(tmp, out)
    if remove:
        part.unlink(missing_ok=True)
    return SalvageResult(part, out, len(rec.messages), rec.error)


def set_aside(result: SalvageResult, path: Path) -> SalvageResult:
    """``result`` with its output moved off ``path`` (to ``NAME.salvaged-N.mcap``)."""
    if result.output is None or result.output != path:
        return result
    free = _salvaged_name(path.with_name(path.name + ".part"))
    os.replace(result.output, free)
    return dataclasses.replace(result, output=free)


def _is_locked(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing releases our lock, if we got it
    return False


def salvage_leftovers(directory: str | os.PathLike[str],
                      pattern: str = "*.mcap.part") -> list[SalvageResult]:
    """Salvage every ``*.mcap.part`` in ``directory`` that no live writer holds.

    A writer holds an exclusive ``flock`` on its ``.part`` file; the kernel drops
    it when the process dies (even by SIGKILL), so a file that can be locked is a
    leftover.
    """
    out: list[SalvageResult] = []
    d = Path(directory)
    if not d.is_dir():
        return out
    for part in sorted(d.glob(pattern)):
        if not _is_locked(part):
            out.append(salvage(part))
    return out
