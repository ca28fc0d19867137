"""A Python client of the MeshDMP planning service.

Errors say which of three things went wrong (all are ``meshdmp.errors.ServiceError``
or its subclasses, so ``except MeshDMPError`` catches them):

* :class:`~meshdmp.errors.NoServerError` — nobody answered. Zenoh gives the same
  empty answer when no server serves the key and when access control refuses the
  query, so the message names both (and which servers are alive, if any);
* :class:`~meshdmp.errors.BadRequestError` — the server says the request is malformed;
* :class:`~meshdmp.errors.RequestRefusedError` — the server refused a well-formed
  request (unknown skill, point off the surface, busy, ...); ``.code`` says which;
* :class:`~meshdmp.errors.ServiceTimeoutError` — a server took the request but did
  not finish answering within the timeout.

A plan reply becomes a :class:`PlannedTrajectory` in :mod:`meshdmp.client.planned_trajectory`;
a stream is received by :class:`StreamReceiver` (:mod:`meshdmp.client.stream_receiver`).
Both are importable from here too.

Example
-------
>>> with Client(["tcp/127.0.0.1:7447"]) as c:          # doctest: +SKIP
...     skill = c.fit("paper_surface")                  # built-in figure-8 demonstration
...     traj = c.plan("paper_surface", skill["skill"]["id"], duration=4.0)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import msgspec
import numpy as np

from meshdmp.errors import (
    BadRequestError,
    NoServerError,
    ProtocolError,
    RequestRefusedError,
    ServiceError,
    ServiceTimeoutError,
)
from meshdmp.limits import MotionLimits
from meshdmp.protocol import binary_parts
from meshdmp.protocol import keys
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints
from meshdmp.protocol import tls
from meshdmp.protocol.zconfig import DEFAULT_ENDPOINT, client_config, open_session

from .planned_trajectory import (
    PLAN_REPORT_FIELDS,
    PlannedTrajectory,
    from_binary_parts,
    from_json_parts,
)
from .stream_receiver import StreamReceiver, StreamReport, new_stream_id

__all__ = [
    "DEFAULT_TIMEOUT",
    "PLAN_REPORT_FIELDS",
    "Client",
    "PlannedTrajectory",
    "StreamReceiver",
    "StreamReport",
    "new_stream_id",
]

#: default time allowed for one request, s
DEFAULT_TIMEOUT = 30.0


class Client:
    """Talk to MeshDMP servers over zenoh.

    Parameters
    ----------
    connect : sequence of str, optional
        Endpoints to connect to (default ``tcp/127.0.0.1:7447``). Ignored with ``session``.
    timeout : float
        Seconds allowed per request (plans and fits of long demonstrations take longer:
        raise it, or pass ``timeout=`` per call).
    wait : float
        Seconds to keep retrying while no server answers (e.g. during a restart); 0 fails
        at once with :class:`NoServerError`.
    session : zenoh.Session, optional
        Use an existing session (not closed by :meth:`close`).
    config_file : path, optional
        A zenoh JSON5 config (authentication, TLS) for the client's own session.
    """

    def __init__(self, connect: Sequence[str] | None = None, *, timeout: float = DEFAULT_TIMEOUT,
                 wait: float = 0.0, session: Any = None, mode: str = "peer",
                 config_file: str | None = None) -> None:
        self.timeout = float(timeout)
        self.wait = float(wait)
        self.endpoints = list(connect or [DEFAULT_ENDPOINT])
        self._own = session is None
        self._tls: dict[str, Any] = {}
        if session is None:
            conf = client_config(self.endpoints, mode=mode, config_file=config_file)
            self._tls = tls.tls_settings(conf)
            session = open_session(conf)
        self.session = session

    def close(self) -> None:
        if self._own and self.session is not None:
            self.session.close()
        self.session = None

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- plumbing -----------------------------------------------------------------------------
    def servers(self, timeout: float = 2.0) -> list[str]:
        """Ids of the servers whose liveliness token is visible now."""
        out = []
        for r in self.session.liveliness().get(keys.SERVERS_ALL, timeout=timeout):
            if r.ok is not None:
                out.append(keys.last_chunk(r.ok.key_expr))
        return sorted(set(out))

    def _no_server(self, key: str) -> NoServerError:
        alive = self._alive_servers()
        if alive:
            # a server killed a moment ago may still be listed until zenoh notices its link
            # close (a few ms when idle, longer on a busy machine): ask once more
            time.sleep(0.5)
            alive = self._alive_servers()
        where = ", ".join(self.endpoints) if self._own else "this session's endpoints"
        mesh = keys.mesh_of(key)
        served = self._served_meshes() if alive and mesh not in (None, "*") else []
        if served and mesh not in served:
            return NoServerError(
                f"no reply on {key}: no server serves mesh {mesh!r} (a query for a mesh "
                f"nobody serves gets no reply: the mesh is in the key); served: "
                f"{', '.join(served)} (list them with Client.meshes() or `meshdmp meshes`)")
        if alive:
            return NoServerError(
                f"no reply on {key}: servers {', '.join(alive)} are up but none answered — "
                "none of them serves what this key names (list the served meshes with "
                "Client.meshes() or `meshdmp meshes`), or access control refuses this "
                "session for that key (zenoh cannot tell these apart)")
        problems = tls.diagnose(self._tls, self.endpoints) if self._own else []
        if problems:  # a TLS link that never came up: say which peer refused what
            return NoServerError(f"no reply on {key}: no link to {where}: "
                                 + "; ".join(problems))
        return NoServerError(
            f"no reply on {key}: no MeshDMP server is reachable at {where} (no liveliness "
            f"token under {keys.SERVERS_ALL}), or access control refuses this session — zenoh "
            "cannot tell these apart. Start one with `meshdmp serve`, check --connect, and "
            "check this session's credentials")

    def _alive_servers(self) -> list[str]:
        try:
            return self.servers(timeout=1.0)
        except Exception:
            return []

    def _served_meshes(self, timeout: float = 1.0) -> list[str]:
        """Names of the meshes the visible servers serve ([] if none answers in time)."""
        import zenoh

        try:
            replies = self.session.get(keys.meshes_key(), payload=messages.MeshesRequest().encode(),
                                       target=zenoh.QueryTarget.ALL, timeout=timeout)
            return sorted({messages.decode_reply(r.ok.payload.to_bytes())["mesh"]["name"]
                           for r in replies if r.ok is not None})
        except Exception:
            return []

    def _get(self, key: str, request: messages.Request, *, target: str = "best",
             timeout: float | None = None,
             on_reply: Callable[[dict[str, Any]], bool] | None = None) -> list[dict[str, Any]]:
        """Send one query; decoded replies (ok or error). Retries while nobody answers.

        ``on_reply(reply)`` sees each reply as it arrives; returning True drops it from the
        result (used for progress messages).
        """
        import zenoh

        timeout = self.timeout if timeout is None else float(timeout)
        zt = {"best": zenoh.QueryTarget.BEST_MATCHING, "all": zenoh.QueryTarget.ALL}[target]
        payload = request.encode()
        deadline = time.monotonic() + self.wait
        while True:
            replies: list[dict[str, Any]] = []
            timed_out = False
            for r in self.session.get(key, payload=payload,
                                      encoding=zenoh.Encoding.APPLICATION_JSON, target=zt,
                                      consolidation=zenoh.ConsolidationMode.NONE,
                                      timeout=timeout):
                if r.ok is not None:
                    data = r.ok.payload.to_bytes()
                    if binary_parts.is_binary_part(data):  # a binary part of a plan or geometry reply
                        replies.append({"ok": True, "binary": data})
                        continue
                    try:
                        rep = messages.decode_reply(data)
                    except ProtocolError as exc:
                        raise ServiceError(f"unreadable reply on {key}: {exc}") from None
                    if on_reply is not None and on_reply(rep):
                        continue
                    replies.append(rep)
                else:
                    err = r.err.payload.to_bytes()
                    try:
                        replies.append(messages.decode_reply(err))
                    except ProtocolError:
                        text = err.decode("utf-8", "replace")
                        if text.lower() == "timeout":
                            timed_out = True
                        else:
                            raise ServiceError(f"zenoh error on {key}: {text}") from None
            if timed_out:
                got = f" after {len(replies)} reply part(s)" if replies else ""
                raise ServiceTimeoutError(
                    f"{key}: a server took the request but did not finish answering within "
                    f"{timeout:g} s{got}; it may be busy planning — retry with a longer "
                    "timeout (--timeout)")
            if replies:
                return replies
            if time.monotonic() >= deadline:
                raise self._no_server(key)
            time.sleep(0.2)

    @staticmethod
    def _raise(rep: dict[str, Any], key: str) -> None:
        err = rep["error"]
        code, text = err["code"], err["message"]
        server = rep.get("server", "?")
        cls = BadRequestError if code in messages.CLIENT_FAULT_CODES else RequestRefusedError
        raise cls(f"server {server} refused {key} ({code}): {text}", code=code,
                  server_message=text, details=err)

    @classmethod
    def _raise_on_error(cls, replies: list[dict[str, Any]], key: str) -> None:
        """Raise the first error reply among ``replies`` (if any)."""
        for rep in replies:
            if not rep["ok"]:
                cls._raise(rep, key)

    def _one(self, key: str, request: messages.Request, *, target: str = "best",
             timeout: float | None = None) -> dict[str, Any]:
        """The first successful reply; otherwise raise the first error."""
        replies = self._get(key, request, target=target, timeout=timeout)
        for rep in replies:
            if rep["ok"]:
                return rep
        self._raise(replies[0], key)
        raise AssertionError  # pragma: no cover

    # -- API ----------------------------------------------------------------------------------
    def meshes(self, mesh: str = "*", timeout: float | None = None) -> list[dict[str, Any]]:
        """Every served mesh: its ``info()`` plus ``server`` (one entry per server and mesh)."""
        key = keys.meshes_key(mesh)
        replies = self._get(key, messages.MeshesRequest(), target="all", timeout=timeout)
        self._raise_on_error(replies, key)
        out = [{**rep["mesh"], "server": rep["server"]} for rep in replies]
        return sorted(out, key=lambda m: (m["name"], m["server"]))

    def fit(self, mesh: str, t: Any = None, positions: Any = None, *, n_basis: int | None = None,
            alpha: float | None = None, name: str | None = None, period: float | None = None,
            dt: float = 0.001, amplitude: float | None = None,
            frame: Literal["centre", "velocity"] | None = None,
            timeout: float | None = None) -> dict[str, Any]:
        """Fit a skill on ``mesh`` from a recording ``(t (n,), positions (n, 3))`` of one or
        several cycles (``period`` s if known, else the server estimates it), or from the
        server's built-in figure-8 (of ``period``, default 2 s) when none is given.

        Returns the reply: ``skill`` (summary with ``id``), ``rmse`` (m), ``period`` (s),
        ``demo`` (what the server found in the recording: cycles, noise, hover, ...).
        ``frame``: the forcing term's frame, ``"centre"`` (default) or ``"velocity"``.
        """
        if t is None and positions is None:
            demo = messages.Demonstration(builtin="figure8", period=period, dt=dt,
                                     amplitude=amplitude)
        else:
            demo = messages.Demonstration(t=np.asarray(t, float), positions=np.asarray(positions,
                                                                                 float),
                                     period=period)
        req = messages.FitRequest(demo=demo, n_basis=n_basis, alpha=alpha, name=name, frame=frame)
        return self._one(keys.fit_key(mesh), req, timeout=timeout)

    def skills(self, timeout: float | None = None) -> list[dict[str, Any]]:
        """Stored skills of every server (deduplicated by id; ``servers`` lists where)."""
        replies = self._get(keys.SKILLS_LIST, messages.SkillsListRequest(), target="all",
                            timeout=timeout)
        self._raise_on_error(replies, keys.SKILLS_LIST)
        found: dict[str, dict[str, Any]] = {}
        for rep in replies:
            for s in rep["skills"]:
                entry = found.setdefault(s["id"], {**s, "servers": []})
                entry["servers"].append(rep["server"])
        return sorted(found.values(), key=lambda s: (s["created_ns"], s["id"]))

    def skill(self, skill_id: str, timeout: float | None = None) -> dict[str, Any]:
        """One skill: ``skill`` (summary) and ``params`` (``MeshDMP.to_dict()``)."""
        return self._one(keys.SKILLS_GET, messages.SkillGetRequest(skill=skill_id), target="all",
                         timeout=timeout)

    def delete_skill(self, skill_id: str, timeout: float | None = None) -> dict[str, Any]:
        """Delete a skill on every server that has it (admin key)."""
        return self._one(keys.SKILLS_DELETE, messages.SkillDeleteRequest(skill=skill_id),
                         target="all", timeout=timeout)

    def plan(self, mesh: str, skill: str, *, start: Any = None, centre: Any = None,
             centre_path: tuple[Any, Any] | None = None, duration: float = 15.0,
             dt: float = 0.001, orientation: bool = True, cutoff_hz: float = 5.0,
             tool: messages.ToolSpec | dict[str, Any] | None = None, allow_gouge: bool = False,
             limits: Any = None, time_scaling: bool = False, period: float | None = None,
             encoding: Literal["json", "binary"] = "binary", robot: str | None = None,
             spin: float | None = None, timeout: float | None = None) -> PlannedTrajectory:
        """Plan a trajectory (reassembled from the chunked reply).

        ``centre_path`` is ``(t (k,), points (k, 3))`` for a moving centre. ``tool`` (a
        :class:`~meshdmp.protocol.messages.ToolSpec` or its dict) asks for a tool clearance
        check: a plan that gouges raises RequestRefusedError with code ``gouging`` (its
        ``details["clearance"]`` says where) unless ``allow_gouge``. ``limits`` (a
        :class:`~meshdmp.limits.MotionLimits` or its dict; default the bridge's defaults):
        a plan over them raises RequestRefusedError with code ``limits`` (``details
        ["limits"]`` names them and the samples) unless ``time_scaling`` slows it down. ``period`` (s) sets the cycle period
        (default the demonstration's). ``encoding``: how the samples travel, ``"binary"``
        (default: binary parts, protocol/README.md) or ``"json"`` (the same numbers, bit for
        bit, several times slower). ``robot``: a robot id whose cell the server knows: the plan
        is checked against its arm (a plan it cannot execute raises RequestRefusedError with
        code ``unreachable`` or ``collision``, ``details["cell"]`` naming the sample, joint or
        link and margin) and ``report["cell"]`` carries the chosen tool ``spin`` and the joint
        path's margins; ``spin`` (rad) fixes the spin about the tool axis instead.
        """
        req = messages.PlanRequest(skill=skill, start=_opt(start), centre=_opt(centre),
                              centre_path=_path(centre_path), duration=duration, dt=dt,
                              orientation=orientation, cutoff_hz=cutoff_hz, tool=_tool(tool),
                              allow_gouge=allow_gouge, limits=_limits(limits),
                              time_scaling=time_scaling, period=period, encoding=encoding,
                              robot=robot, spin=spin)
        key = keys.plan_key(mesh)
        replies = self._get(key, req, timeout=timeout)
        bad = [r for r in replies if not r["ok"]]
        if bad and encoding == "binary" and _refused_field(bad[0], "encoding"):
            # a server from before binary plan parts: ask it in JSON, the same numbers
            replies = self._get(key, msgspec.structs.replace(req, encoding="json"),
                                timeout=timeout)
        self._raise_on_error(replies, key)
        heads, blobs = _split_binary(replies)
        if heads and heads[0].get("encoding") == "binary":
            return from_binary_parts(key, heads, blobs)
        return from_json_parts(key, replies)

    def geometry(self, mesh: str, timeout: float | None = None) -> dict[str, Any]:
        """A served mesh's geometry: ``vertices`` (n, 3) m, ``faces`` (m, 3), ``units``,
        ``hash`` (checked against the bytes received), ``n_vertices``, ``n_faces``,
        ``server``."""
        key = keys.geometry_key(mesh)
        replies = self._get(key, messages.GeometryRequest(), timeout=timeout)
        self._raise_on_error(replies, key)
        heads, blobs = _split_binary(replies)
        if len(heads) != 1 or len(blobs) != 1:
            raise ServiceError(f"{key}: incomplete geometry reply ({len(heads)} JSON, "
                               f"{len(blobs)} binary replies); retry")
        try:
            V, F, digest = binary_parts.decode_geometry(blobs[0])
        except ProtocolError as exc:
            raise ServiceError(f"{key}: unreadable geometry: {exc}") from None
        head = heads[0]
        if digest != head["hash"]:
            raise ServiceError(f"{key}: the geometry received hashes to {digest}, the server "
                               f"says {head['hash']}: corrupted in transit — retry")
        return {**head, "vertices": V, "faces": F}

    def start_stream(self, mesh: str, skill: str, *, stream_id: str | None = None,
                     start: Any = None, centre: Any = None,
                     centre_path: tuple[Any, Any] | None = None, duration: float = 15.0,
                     rate_hz: float | None = None, chunk_size: int | None = None,
                     lead_s: float | None = None, delay_s: float | None = None,
                     cutoff_hz: float = 5.0, tool: messages.ToolSpec | dict[str, Any] | None = None,
                     allow_gouge: bool = False, limits: Any = None, time_scaling: bool = False,
                     period: float | None = None, robot: str | None = None,
                     spin: float | None = None,
                     timeout: float | None = None) -> dict[str, Any]:
        """Ask a server to plan and stream; the reply has ``stream_id``, ``header``, keys.

        Subscribe first (:meth:`open_stream`) with your own ``stream_id`` to miss nothing.
        ``tool`` / ``allow_gouge`` / ``period`` / ``robot`` / ``spin``: as in :meth:`plan`
        (a ``stream_id`` that is a robot's id is checked against that robot's cell even
        without ``robot``); ``limits`` / ``time_scaling``: its limit check (a refused plan is
        never streamed).
        """
        req = messages.StreamStartRequest(skill=skill, start=_opt(start), centre=_opt(centre),
                                     centre_path=_path(centre_path), duration=duration,
                                     cutoff_hz=cutoff_hz, stream_id=stream_id, rate_hz=rate_hz,
                                     chunk_size=chunk_size, lead_s=lead_s, delay_s=delay_s,
                                     tool=_tool(tool), allow_gouge=allow_gouge, period=period,
                                     limits=_limits(limits), time_scaling=time_scaling,
                                     robot=robot, spin=spin)
        return self._one(keys.stream_start_key(mesh), req, timeout=timeout)

    def open_stream(self, stream_id: str | None = None) -> StreamReceiver:
        """Subscribe to a stream's keys (choose the id here, then :meth:`start_stream`)."""
        return StreamReceiver(self.session, stream_id or new_stream_id())

    def stream(self, mesh: str, skill: str, *, silence_timeout: float = 5.0,
               on_chunk: Callable[[setpoints.SetpointChunk], None] | None = None,
               **kwargs: Any) -> StreamReport:
        """Subscribe, start a stream, receive all of it; returns the receiver's report."""
        with self.open_stream(kwargs.pop("stream_id", None)) as rx:
            rep = self.start_stream(mesh, skill, stream_id=rx.stream_id, **kwargs)
            rx.use_header(setpoints.StreamHeader.from_dict(rep["header"]))
            return rx.run(timeout=silence_timeout, on_chunk=on_chunk)

    def stop_stream(self, stream_id: str = "*", timeout: float | None = None) -> list[dict]:
        """Stop a stream (``"*"``: every stream of every server); what was stopped."""
        key = f"{keys.PREFIX}/stream/*/stop" if stream_id == "*" else \
            keys.stream_stop_key(stream_id)
        replies = self._get(key, messages.StreamStopRequest(), target="all", timeout=timeout)
        ok = [r for r in replies if r["ok"]]
        if not ok:
            self._raise(replies[0], key)
        return [s for r in ok for s in r["stopped"]]

    def warmup(self, mesh: str, centres: Any = None, *, path: Any = None,
               spacing: float | None = None, radius: float | None = None,
               progress: Callable[[dict[str, Any]], None] | None = None,
               timeout: float | None = None) -> list[dict[str, Any]]:
        """Admin: warm the geodesic cache of ``mesh`` on every server serving it.

        ``progress(reply)`` receives progress replies (``done``, ``total``). Returns one
        result per server (``stats``: the cache statistics, ``seconds``).
        """
        req = messages.WarmupRequest(centres=None if centres is None else np.asarray(centres, float),
                                path=None if path is None else np.asarray(path, float),
                                spacing=spacing, radius=radius)
        key = keys.warmup_key(mesh)

        def on_reply(rep: dict[str, Any]) -> bool:
            if rep.get("ok") and rep.get("type") == "progress":
                if progress is not None:
                    progress(rep)
                return True
            return False

        replies = self._get(key, req, target="all", timeout=timeout, on_reply=on_reply)
        self._raise_on_error(replies, key)
        return replies

    def status(self, timeout: float | None = None) -> list[dict[str, Any]]:
        """Status of every server (streams with lateness, workers, pending requests)."""
        return [r for r in self._get(keys.STATUS_ALL, messages.Request(), target="all",
                                     timeout=timeout) if r["ok"]]


def _refused_field(reply: dict[str, Any], name: str) -> bool:
    """Whether an error reply refuses a request for carrying the field ``name`` (a server
    older than that field)."""
    err = reply.get("error") or {}
    return err.get("code") == messages.BAD_REQUEST and f"unknown field `{name}`" in str(
        err.get("message", ""))


def _split_binary(replies: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[bytes]]:
    """The JSON replies and the binary parts (in arrival order) of a reply."""
    return ([r for r in replies if "binary" not in r],
            [r["binary"] for r in replies if "binary" in r])


def _opt(p: Any) -> np.ndarray | None:
    return None if p is None else np.asarray(p, float).reshape(3)


def _tool(tool: messages.ToolSpec | dict[str, Any] | None) -> messages.ToolSpec | None:
    if tool is None or isinstance(tool, messages.ToolSpec):
        return tool
    return messages.ToolSpec.from_dict(dict(tool), "Client.plan")


def _limits(limits: Any) -> Any:
    """A MotionLimits (or None) from a MotionLimits or a dict of its fields."""
    if limits is None or isinstance(limits, MotionLimits):
        return limits
    return MotionLimits.from_dict(dict(limits))


def _path(path: tuple[Any, Any] | None) -> messages.CentrePath | None:
    if path is None:
        return None
    t, points = path
    return messages.CentrePath(t=np.asarray(t, float), points=np.asarray(points, float))

