"""Reading a recording: a linear read of an MCAP file, finished or truncated.

``make_reader(...).iter_messages()`` fails on a truncated file (DESIGN-NOTES §MCAP); a linear
read (mcap's ``StreamReader``) that stops at the first incomplete record keeps every complete
chunk, so a recording cut off by a crash is read as far as it was written
(:func:`read_recording`), summarised (:func:`summarize`) and salvaged
(:mod:`meshdmp.protocol.recording_salvage`) by the same read.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from meshdmp.errors import RecordingError

__all__ = ["Recording", "TopicInfo", "read_linear", "read_recording", "summarize"]


@dataclass
class TopicInfo:
    """Per-topic summary of a recording."""

    topic: str
    schema: str
    encoding: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class Recording:
    """An MCAP file read linearly (finished or truncated).

    Attributes
    ----------
    path : Path
    complete : bool
        The file ended with a footer (finished cleanly).
    error : str or None
        Why a truncated file stopped being readable.
    schemas : dict
        Schema id -> (name, encoding, data bytes).
    channels : dict
        Channel id -> (topic, message_encoding, schema_id).
    messages : list of tuple
        ``(channel_id, log_time_ns, publish_time_ns, data bytes)`` in file order.
    attachments : list of tuple
        ``(name, media_type, data bytes)``.
    metadata : list of tuple
        ``(name, dict)``.
    """

    path: Path
    complete: bool = False
    error: str | None = None
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, str, int]] = field(default_factory=dict)
    messages: list[tuple[int, int, int, bytes]] = field(default_factory=list)
    attachments: list[tuple[str, str, bytes]] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)

    def topics(self) -> dict[str, TopicInfo]:
        """Topic -> :class:`TopicInfo` (schema name, count, first/last log time)."""
        out: dict[str, TopicInfo] = {}
        for cid, (topic, enc, sid) in self.channels.items():
            out[topic] = TopicInfo(topic, self.schemas.get(sid, ("", "", b""))[0], enc)
        by_id = {cid: out[t] for cid, (t, _, _) in self.channels.items()}
        for cid, log, _pub, _data in self.messages:
            info = by_id[cid]
            info.count += 1
            info.first_ns = log if info.first_ns is None else min(info.first_ns, log)
            info.last_ns = log if info.last_ns is None else max(info.last_ns, log)
        return out

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """``(log_time_ns, decoded JSON object)`` of every message on ``topic``."""
        ids = {cid for cid, (t, _, _) in self.channels.items() if t == topic}
        return [(log, json.loads(data)) for cid, log, _, data in self.messages if cid in ids]

    def poses(self, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time series of a ``PoseInFrame`` or ``FrameTransform`` topic.

        Returns
        -------
        t_ns : array, shape (n,), int64
            ``timestamp`` fields.
        positions : array, shape (n, 3)
        orientations : array, shape (n, 4), x y z w
        """
        rows = self.decoded(topic)
        t = np.empty(len(rows), dtype=np.int64)
        P, Q = np.empty((len(rows), 3)), np.empty((len(rows), 4))
        for i, (_, m) in enumerate(rows):
            ts = m["timestamp"]
            t[i] = ts["sec"] * 1_000_000_000 + ts["nsec"]
            if "pose" in m:
                p, q = m["pose"]["position"], m["pose"]["orientation"]
            else:
                p, q = m["translation"], m["rotation"]
            P[i] = (p["x"], p["y"], p["z"])
            Q[i] = (q["x"], q["y"], q["z"], q["w"])
        return t, P, Q


def read_linear(path: Path) -> Recording:
    """Every complete record of an MCAP file, read in file order (a finished file, or a
    truncated one up to its last complete chunk: :attr:`Recording.error` says why it stops).

    Raises
    ------
    RecordingError
        The path cannot be read, or a tiny file holds no MCAP record at all.
    """
    from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    rec = Recording(Path(path))
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror}); check the path") from None
    if size == 0:
        rec.error = "empty file (the writer was killed before its first flush)"
        return rec
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for r in reader.records:
                if isinstance(r, Schema):
                    rec.schemas[r.id] = (r.name, r.encoding, bytes(r.data))
                elif isinstance(r, Channel):
                    rec.channels[r.id] = (r.topic, r.message_encoding, r.schema_id)
                elif isinstance(r, Message):
                    rec.messages.append((r.channel_id, r.log_time, r.publish_time, bytes(r.data)))
                elif isinstance(r, Attachment):
                    rec.attachments.append((r.name, r.media_type, bytes(r.data)))
                elif isinstance(r, Metadata):
                    rec.metadata.append((r.name, dict(r.metadata)))
                elif isinstance(r, Footer):
                    rec.complete = True
        except Exception as exc:  # truncated / corrupt tail: keep what was complete
            rec.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if not rec.schemas and not rec.messages and size < 8:
                raise RecordingError(f"{path}: not an MCAP file ({rec.error})") from None
    if not rec.complete and rec.error is None:
        rec.error = "file ends without a footer"
    return rec


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read an MCAP recording, finished or truncated (a linear read; see :class:`Recording`).

    Raises
    ------
    RecordingError
        The path cannot be read or holds no MCAP data at all.
    """
    path = Path(path)
    rec = read_linear(path)
    if not rec.complete and not rec.messages and not rec.schemas and rec.error and \
            "magic" in rec.error.lower():
        raise RecordingError(f"{path}: not an MCAP file ({rec.error})")
    return rec


def summarize(path: str | os.PathLike[str]) -> dict[str, Any]:
    """JSON-able summary: topics (schema, count, first/last s), span, attachments, metadata."""
    rec = read_recording(path)
    topics = rec.topics()
    firsts = [i.first_ns for i in topics.values() if i.first_ns is not None]
    lasts = [i.last_ns for i in topics.values() if i.last_ns is not None]
    return {
        "path": str(rec.path),
        "complete": rec.complete,
        "error": rec.error,
        "messages": len(rec.messages),
        "start_ns": min(firsts) if firsts else None,
        "end_ns": max(lasts) if lasts else None,
        "duration_s": (max(lasts) - min(firsts)) / 1e9 if firsts else 0.0,
        "topics": {t: {"schema": i.schema, "encoding": i.encoding, "count": i.count,
                       "first_ns": i.first_ns, "last_ns": i.last_ns}
                   for t, i in sorted(topics.items())},
        "schemas": sorted({s[0] for s in rec.schemas.values()}),
        "attachments": [{"name": n, "media_type": m, "bytes": len(d)} for n, m, d in rec.attachments],
        "metadata": {n: d for n, d in rec.metadata},
    }
