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

Example
-------
>>> with Client(["tcp/127.0.0.1:7447"]) as c:          # doctest: +SKIP
...     skill = c.fit("paper_surface")                  # built-in figure-8 demonstration
...     traj = c.plan("paper_surface", skill["skill"]["id"], duration=4.0)
"""

from __future__ import annotations

import queue
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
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
from meshdmp.protocol import binary_parts as bp
from meshdmp.protocol import keys
from meshdmp.protocol import messages as msg
from meshdmp.protocol import setpoints as sp
from meshdmp.protocol import tls
from meshdmp.protocol.zconfig import DEFAULT_ENDPOINT, client_config, open_session

__all__ = [
    "DEFAULT_TIMEOUT",
    "PLAN_REPORT_FIELDS",
    "Client",
    "PlannedTrajectory",
    "StreamReceiver",
    "StreamReport",
    "new_stream_id",
]

#: plan reply fields that describe the whole plan (PlannedTrajectory.report)
PLAN_REPORT_FIELDS = ("peaks", "limits", "tool_orientation", "time_scaling", "cell")

#: default time allowed for one request, s
DEFAULT_TIMEOUT = 30.0


@dataclass
class PlannedTrajectory:
    """A trajectory returned by :meth:`Client.plan` (arrays of length n).

    Attributes
    ----------
    t : ndarray, shape (n,)  seconds
    positions, velocities, normals, centres : ndarray, shape (n, 3)  m, m/s, unit, m
    orientations : ndarray, shape (n, 4) or None  unit quaternions x, y, z, w
    hit_boundary : ndarray of bool, shape (n,)
    server, mesh, skill : str
    dt : float
    clearance : dict or None
        Tool clearance summary when the request gave a ``tool`` (protocol/README.md, plan).
    report : dict
        ``peaks``, ``limits``, ``tool_orientation`` and ``time_scaling`` of the reply
        (protocol/README.md, plan).
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    normals: np.ndarray
    orientations: np.ndarray | None
    hit_boundary: np.ndarray
    centres: np.ndarray | None
    server: str
    mesh: str
    skill: str
    dt: float
    clearance: dict[str, Any] | None = None
    report: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class StreamReport:
    """What a stream receiver saw.

    ``gaps`` lists ``(expected_seq, received_first_seq)`` for every jump forward;
    ``out_of_order`` counts chunks that arrived with a seq already passed (duplicates
    or reordering); ``lateness_ms`` is the server's send lateness per chunk,
    ``latency_ms`` the one-way delay (meaningful on one machine or synchronised clocks).
    ``bridge`` is the last state the robot-side bridge of this stream published (None:
    no bridge reported); when one did, the stream is complete only if the bridge's run
    completed, and :attr:`failure` says what the robot did instead.
    """

    header: sp.StreamHeader | None = None
    end: sp.StreamEnd | None = None
    setpoints: int = 0
    chunks: int = 0
    gaps: list[tuple[int, int]] = field(default_factory=list)
    out_of_order: int = 0
    lateness_ms: list[float] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)
    server_gone: bool = False
    bridge: sp.BridgeState | None = None

    @property
    def complete(self) -> bool:
        """Every set-point arrived once, in order, the end said ``completed``, and the
        bridge (if one reported) played it to the end."""
        return (self.header is not None and self.end is not None
                and self.end.reason == "completed" and not self.gaps
                and self.out_of_order == 0 and self.setpoints == self.header.n_setpoints
                and self.failure is None)

    @property
    def failure(self) -> str | None:
        """What the robot-side bridge did instead of completing the stream (None: it
        completed, or no bridge reported)."""
        b = self.bridge
        if b is None:
            return None
        if not b.final:
            return (f"bridge of {b.stream_id} sent no final state (last: {b.state}, "
                    f"{b.played} played)")
        if b.outcome == "completed" and not b.rejected_total:
            return None
        reasons = ", ".join(f"{k} {n}" for k, n in sorted(b.rejected.items()))
        return (f"the robot's bridge ended {b.outcome!r} ({b.message}): {b.accepted} of "
                f"{b.received} set-points accepted, {b.rejected_total} rejected"
                + (f" ({reasons})" if reasons else "") + f", {b.played} played")

    def summary(self) -> dict[str, Any]:
        """JSON-able digest with lateness/latency percentiles (ms)."""
        def pct(x: list[float]) -> dict[str, float]:
            a = np.asarray(x, float)
            if not a.size:
                return {}
            return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
                    "max": float(a.max())}

        return {"stream_id": self.header.stream_id if self.header else None,
                "expected": self.header.n_setpoints if self.header else None,
                "received": self.setpoints, "chunks": self.chunks, "gaps": len(self.gaps),
                "out_of_order": self.out_of_order,
                "end": self.end.reason if self.end else None, "complete": self.complete,
                "server_gone": self.server_gone, "send_lateness_ms": pct(self.lateness_ms),
                "latency_ms": pct(self.latency_ms),
                "bridge": None if self.bridge is None else {
                    k: v for k, v in self.bridge.to_dict().items() if k not in ("version", "type")},
                "failure": self.failure}


class StreamReceiver:
    """Subscribe to one stream's keys (before it starts) and collect what arrives.

    Use :meth:`chunks` to iterate the set-point chunks as they come, or :meth:`run` to
    consume everything and get a :class:`StreamReport`. Server liveliness tokens are
    watched from subscribe time (``meshdmp/v1/servers/*``, with history): iteration ends
    with ``report.server_gone`` when the stream's server (named by the header) has
    disappeared — also before the header arrived or was given by :meth:`use_header` —
    or, while no header is known, when every server seen since subscribing is gone.
    """

    def __init__(self, session: Any, stream_id: str) -> None:
        self.stream_id = keys.check_id(stream_id, what="stream id")
        self.report = StreamReport()
        self._q: queue.Queue = queue.Queue()
        self._session = session
        self._next_seq = 0
        self._end_at = self._heard = 0.0
        self._alive: set[str] = set()  # server ids seen alive since subscribing
        self._gone: set[str] = set()   # ... and seen disappearing
        put = self._q.put

        def on_data(sample: Any) -> None:
            put(("data", sample.payload.to_bytes(), time.time_ns()))

        def on_control(sample: Any) -> None:
            put(("control", sample.payload.to_bytes(), time.time_ns()))

        def on_bridge(sample: Any) -> None:
            put(("bridge", sample.payload.to_bytes(), time.time_ns()))

        import zenoh

        def on_live(sample: Any) -> None:
            put(("live", (keys.last_chunk(sample.key_expr),
                          sample.kind == zenoh.SampleKind.PUT), time.time_ns()))

        self._subs = [session.declare_subscriber(keys.setpoints_key(stream_id), on_data),
                      session.declare_subscriber(keys.control_key(stream_id), on_control),
                      session.declare_subscriber(keys.bridge_state_key(stream_id), on_bridge),
                      session.liveliness().declare_subscriber(keys.SERVERS_ALL, on_live,
                                                              history=True)]

    def use_header(self, header: sp.StreamHeader) -> None:
        """Take the header from the stream-start reply if it was not received (yet)."""
        if self.report.header is None:
            self.report.header = header

    def _live(self, server: str, alive: bool) -> None:
        if alive:
            self._alive.add(server)
            self._gone.discard(server)
        elif server in self._alive:
            self._alive.discard(server)
            self._gone.add(server)

    def _server_gone(self) -> bool:
        h = self.report.header
        if h is not None and h.server:
            return h.server in self._gone
        return bool(self._gone) and not self._alive

    #: after the end message, how long to wait for chunks still in flight, s
    END_GRACE = 0.5
    #: after the end message, how long to wait for a reporting bridge's final state, s
    #: (it plays out behind the stream: lead, jitter buffer, stop ramp, hold)
    BRIDGE_GRACE = 5.0

    def _finished(self) -> bool:
        r = self.report
        if not r.server_gone and r.end is None and self._server_gone():
            r.server_gone = True
        if r.server_gone:
            return True
        if r.end is None or self._next_seq <= r.end.last_seq:
            return False
        return (r.bridge is None or r.bridge.final
                or time.monotonic() > self._end_at + self.BRIDGE_GRACE)

    def _wait(self, timeout: float) -> float:
        """How long to wait for the next message."""
        r = self.report
        if r.end is None:  # silence of the server (a bridge's states do not count)
            return max(0.0, self._heard + timeout - time.monotonic())
        if self._next_seq <= r.end.last_seq:
            return self.END_GRACE  # chunks in flight
        return max(0.0, self._end_at + self.BRIDGE_GRACE - time.monotonic())  # the bridge

    def chunks(self, timeout: float = 5.0) -> Iterator[sp.SetpointChunk]:
        """Yield set-point chunks until the end message (or silence for ``timeout`` s).

        Chunks published just before the end message may arrive just after it (they
        take separate keys): after the end, chunks up to its ``last_seq`` are still
        awaited for :attr:`END_GRACE` seconds.
        """
        r = self.report
        self._heard = time.monotonic()
        while not self._finished():
            try:
                kind, payload, recv_ns = self._q.get(timeout=self._wait(timeout))
                if kind in ("data", "control"):
                    self._heard = time.monotonic()
                elif r.end is None and time.monotonic() - self._heard > timeout:
                    raise queue.Empty
            except queue.Empty:
                if r.end is not None:
                    break  # the rest is lost: the report shows it (setpoints < expected)
                raise ServiceTimeoutError(
                    f"stream {self.stream_id}: nothing received for {timeout:g} s after "
                    f"{r.setpoints} set-points (server stalled, or network down)") from None
            if kind == "live":
                self._live(*payload)
                continue
            if kind == "bridge":
                try:
                    state = sp.decode_bridge_state(payload)
                except ProtocolError:
                    continue
                if state.stream_id == self.stream_id and not (r.bridge and r.bridge.final):
                    r.bridge = state
                continue
            if kind == "control":
                m = sp.decode_control(payload)
                if isinstance(m, sp.StreamHeader):
                    r.header = m
                else:
                    r.end = m
                    self._end_at = time.monotonic()
                continue
            chunk = sp.decode_chunk(payload)
            if chunk.first_seq < self._next_seq:
                r.out_of_order += 1
                continue
            if chunk.first_seq > self._next_seq:
                r.gaps.append((self._next_seq, chunk.first_seq))
            self._next_seq = chunk.first_seq + chunk.count
            r.chunks += 1
            r.setpoints += chunk.count
            if r.header is not None:
                h = r.header
                sched = h.start_time_ns + int(chunk.t_ns[0]) - h.lead_ns
                r.lateness_ms.append((chunk.send_time_ns - sched) / 1e6)
            r.latency_ms.append((recv_ns - chunk.send_time_ns) / 1e6)
            yield chunk

    def run(self, timeout: float = 5.0,
            on_chunk: Callable[[sp.SetpointChunk], None] | None = None) -> StreamReport:
        """Consume the whole stream; returns the report."""
        for chunk in self.chunks(timeout):
            if on_chunk is not None:
                on_chunk(chunk)
        return self.report

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs = []

    def __enter__(self) -> StreamReceiver:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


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
            replies = self.session.get(keys.meshes_key(), payload=msg.MeshesRequest().encode(),
                                       target=zenoh.QueryTarget.ALL, timeout=timeout)
            return sorted({msg.decode_reply(r.ok.payload.to_bytes())["mesh"]["name"]
                           for r in replies if r.ok is not None})
        except Exception:
            return []

    def _get(self, key: str, request: msg.Request, *, target: str = "best",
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
                    if bp.is_binary_part(data):  # a binary part of a plan or geometry reply
                        replies.append({"ok": True, "binary": data})
                        continue
                    try:
                        rep = msg.decode_reply(data)
                    except ProtocolError as exc:
                        raise ServiceError(f"unreadable reply on {key}: {exc}") from None
                    if on_reply is not None and on_reply(rep):
                        continue
                    replies.append(rep)
                else:
                    err = r.err.payload.to_bytes()
                    try:
                        replies.append(msg.decode_reply(err))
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
        cls = BadRequestError if code in msg.CLIENT_FAULT_CODES else RequestRefusedError
        raise cls(f"server {server} refused {key} ({code}): {text}", code=code,
                  server_message=text, details=err)

    def _one(self, key: str, request: msg.Request, *, target: str = "best",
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
        out = []
        for rep in self._get(keys.meshes_key(mesh), msg.MeshesRequest(), target="all",
                             timeout=timeout):
            if not rep["ok"]:
                self._raise(rep, keys.meshes_key(mesh))
            out.append({**rep["mesh"], "server": rep["server"]})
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
            demo = msg.Demonstration(builtin="figure8", period=period, dt=dt,
                                     amplitude=amplitude)
        else:
            demo = msg.Demonstration(t=np.asarray(t, float), positions=np.asarray(positions,
                                                                                 float),
                                     period=period)
        req = msg.FitRequest(demo=demo, n_basis=n_basis, alpha=alpha, name=name, frame=frame)
        return self._one(keys.fit_key(mesh), req, timeout=timeout)

    def skills(self, timeout: float | None = None) -> list[dict[str, Any]]:
        """Stored skills of every server (deduplicated by id; ``servers`` lists where)."""
        found: dict[str, dict[str, Any]] = {}
        for rep in self._get(keys.SKILLS_LIST, msg.SkillsListRequest(), target="all",
                             timeout=timeout):
            if not rep["ok"]:
                self._raise(rep, keys.SKILLS_LIST)
            for s in rep["skills"]:
                entry = found.setdefault(s["id"], {**s, "servers": []})
                entry["servers"].append(rep["server"])
        return sorted(found.values(), key=lambda s: (s["created_ns"], s["id"]))

    def skill(self, skill_id: str, timeout: float | None = None) -> dict[str, Any]:
        """One skill: ``skill`` (summary) and ``params`` (``MeshDMP.to_dict()``)."""
        return self._one(keys.SKILLS_GET, msg.SkillGetRequest(skill=skill_id), target="all",
                         timeout=timeout)

    def delete_skill(self, skill_id: str, timeout: float | None = None) -> dict[str, Any]:
        """Delete a skill on every server that has it (admin key)."""
        return self._one(keys.SKILLS_DELETE, msg.SkillDeleteRequest(skill=skill_id),
                         target="all", timeout=timeout)

    def plan(self, mesh: str, skill: str, *, start: Any = None, centre: Any = None,
             centre_path: tuple[Any, Any] | None = None, duration: float = 15.0,
             dt: float = 0.001, orientation: bool = True, cutoff_hz: float = 5.0,
             tool: msg.ToolSpec | dict[str, Any] | None = None, allow_gouge: bool = False,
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
        req = msg.PlanRequest(skill=skill, start=_opt(start), centre=_opt(centre),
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
            bad = [r for r in replies if not r["ok"]]
        if bad:
            self._raise(bad[0], key)
        heads = [r for r in replies if "binary" not in r]
        if heads and heads[0].get("encoding") == "binary":
            return self._binary_plan(key, heads, [r["binary"] for r in replies
                                                  if "binary" in r])
        parts = {r["part"]: r for r in replies}
        n_parts = replies[0]["parts"]
        if sorted(parts) != list(range(n_parts)) or len(replies) != n_parts:
            raise ServiceError(f"{key}: incomplete plan reply ({len(parts)} of {n_parts} parts, "
                               f"{len(replies)} replies); the server may have gone away — retry")
        ordered = [parts[i] for i in range(n_parts)]

        def cat(name: str, width: int | None) -> np.ndarray | None:
            if any(p.get(name) is None for p in ordered):
                return None
            a = np.concatenate([np.asarray(p[name], float).reshape(-1, *(() if width is None
                                                                        else (width,)))
                                for p in ordered])
            return a

        def need(name: str, width: int | None) -> np.ndarray:
            a = cat(name, width)
            if a is None:
                raise ProtocolError(f"a plan reply part without {name!r}")
            return a

        first = ordered[0]
        traj = PlannedTrajectory(
            t=need("t", None), positions=need("positions", 3), velocities=need("velocities", 3),
            normals=need("normals", 3), orientations=cat("orientations", 4),
            hit_boundary=np.concatenate([np.asarray(p["hit_boundary"], bool) for p in ordered]),
            centres=cat("centres", 3), server=first["server"], mesh=first["mesh"],
            skill=first["skill"], dt=float(first["dt"]), clearance=first.get("clearance"),
            report={k: first.get(k) for k in PLAN_REPORT_FIELDS})
        if len(traj) != first["n"]:
            raise ServiceError(f"{key}: plan reply holds {len(traj)} samples, expected "
                               f"{first['n']}")
        return traj

    @staticmethod
    def _binary_plan(key: str, heads: list[dict[str, Any]],
                     blobs: list[bytes]) -> PlannedTrajectory:
        """A plan from its JSON reply and binary parts (protocol/README.md, plan)."""
        head = heads[0]
        if len(heads) != 1 or len(blobs) != head["parts"]:
            raise ServiceError(f"{key}: incomplete plan reply ({len(blobs)} of {head['parts']} "
                               f"binary parts, {len(heads)} JSON replies); the server may have "
                               "gone away — retry")
        try:
            a = bp.assemble_plan([bp.decode_plan_part(b) for b in blobs])
        except ProtocolError as exc:
            raise ServiceError(f"{key}: unreadable plan reply: {exc}") from None
        if len(a.t) != head["n"]:
            raise ServiceError(f"{key}: plan reply holds {len(a.t)} samples, expected "
                               f"{head['n']}")
        return PlannedTrajectory(
            t=a.t, positions=a.positions, velocities=a.velocities, normals=a.normals,
            orientations=a.orientations, hit_boundary=a.hit_boundary, centres=a.centres,
            server=head["server"], mesh=head["mesh"], skill=head["skill"], dt=float(head["dt"]),
            clearance=head.get("clearance"), report={k: head.get(k) for k in PLAN_REPORT_FIELDS})

    def geometry(self, mesh: str, timeout: float | None = None) -> dict[str, Any]:
        """A served mesh's geometry: ``vertices`` (n, 3) m, ``faces`` (m, 3), ``units``,
        ``hash`` (checked against the bytes received), ``n_vertices``, ``n_faces``,
        ``server``."""
        key = keys.geometry_key(mesh)
        replies = self._get(key, msg.GeometryRequest(), timeout=timeout)
        bad = [r for r in replies if not r["ok"]]
        if bad:
            self._raise(bad[0], key)
        heads = [r for r in replies if "binary" not in r]
        blobs = [r["binary"] for r in replies if "binary" in r]
        if len(heads) != 1 or len(blobs) != 1:
            raise ServiceError(f"{key}: incomplete geometry reply ({len(heads)} JSON, "
                               f"{len(blobs)} binary replies); retry")
        try:
            V, F, digest = bp.decode_geometry(blobs[0])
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
                     cutoff_hz: float = 5.0, tool: msg.ToolSpec | dict[str, Any] | None = None,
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
        req = msg.StreamStartRequest(skill=skill, start=_opt(start), centre=_opt(centre),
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
               on_chunk: Callable[[sp.SetpointChunk], None] | None = None,
               **kwargs: Any) -> StreamReport:
        """Subscribe, start a stream, receive all of it; returns the receiver's report."""
        with self.open_stream(kwargs.pop("stream_id", None)) as rx:
            rep = self.start_stream(mesh, skill, stream_id=rx.stream_id, **kwargs)
            rx.use_header(sp.StreamHeader.from_dict(rep["header"]))
            return rx.run(timeout=silence_timeout, on_chunk=on_chunk)

    def stop_stream(self, stream_id: str = "*", timeout: float | None = None) -> list[dict]:
        """Stop a stream (``"*"``: every stream of every server); what was stopped."""
        key = f"{keys.PREFIX}/stream/*/stop" if stream_id == "*" else \
            keys.stream_stop_key(stream_id)
        replies = self._get(key, msg.StreamStopRequest(), target="all", timeout=timeout)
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
        req = msg.WarmupRequest(centres=None if centres is None else np.asarray(centres, float),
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
        for rep in replies:
            if not rep["ok"]:
                self._raise(rep, key)
        return replies

    def status(self, timeout: float | None = None) -> list[dict[str, Any]]:
        """Status of every server (streams with lateness, workers, pending requests)."""
        return [r for r in self._get(keys.STATUS_ALL, msg.Request(), target="all",
                                     timeout=timeout) if r["ok"]]


def new_stream_id() -> str:
    """A fresh stream id, ``s`` + 12 hex digits."""
    return "s" + uuid.uuid4().hex[:12]


def _refused_field(reply: dict[str, Any], name: str) -> bool:
    """Whether an error reply refuses a request for carrying the field ``name`` (a server
    older than that field)."""
    err = reply.get("error") or {}
    return err.get("code") == msg.BAD_REQUEST and f"unknown field `{name}`" in str(
        err.get("message", ""))


def _opt(p: Any) -> np.ndarray | None:
    return None if p is None else np.asarray(p, float).reshape(3)


def _tool(tool: msg.ToolSpec | dict[str, Any] | None) -> msg.ToolSpec | None:
    if tool is None or isinstance(tool, msg.ToolSpec):
        return tool
    return msg.ToolSpec.from_dict(dict(tool), "Client.plan")


def _limits(limits: Any) -> Any:
    """A MotionLimits (or None) from a MotionLimits or a dict of its fields."""
    if limits is None or isinstance(limits, MotionLimits):
        return limits
    return MotionLimits.from_dict(dict(limits))


def _path(path: tuple[Any, Any] | None) -> msg.CentrePath | None:
    if path is None:
        return None
    t, points = path
    return msg.CentrePath(t=np.asarray(t, float), points=np.asarray(points, float))

