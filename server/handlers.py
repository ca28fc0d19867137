"""Request handlers: plain functions from a decoded request to a reply.

Nothing here touches zenoh, so every handler is testable without a session.
Handlers raise :class:`meshdmp.errors.MeshDMPError` subclasses for user errors;
:func:`meshdmp.protocol.messages.error_reply_for` turns any exception into a
structured error reply. The numerics (fit, plan, warm-up) run in worker
processes (:mod:`meshdmp.server.workers`) on a per-process :class:`Catalog`.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from meshdmp.errors import MessageTooLargeError, NotFoundError, SkillError, StoreUnavailableError
from meshdmp.protocol import binary_parts
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints

from .store import SQLStore

#: skills kept deserialised per worker process
SKILL_CACHE_SIZE = 32
#: how long a plan waits for the store to confirm a cached skill still exists, s (then it
#: plans from the cache: a store that does not answer must not stall plans)
_EXISTS_TIMEOUT_S = 0.5


@dataclass
class MeshEntry:
    """A preloaded mesh with its geodesic cache.

    Attributes
    ----------
    name : str
        Name used in keys (``meshdmp/v1/plan/{name}``).
    mesh : meshdmp.Mesh
    cache : meshdmp.GeodesicCache
    source : str
        ``"builtin:<name>"`` or the file path it was loaded from.
    file_units : str
        The length unit the file was read in (converted to metres on loading).
    """

    name: str
    mesh: Any
    cache: Any
    source: str
    file_units: str = "m"
    _geometry: bytes | None = field(default=None, repr=False)
    _hash: str = field(default="", repr=False)

    @property
    def geometry(self) -> bytes:
        """The binary geometry reply (encoded once)."""
        if self._geometry is None:
            self._geometry = binary_parts.encode_geometry(self.mesh.vertices, self.mesh.faces)
        return self._geometry

    @property
    def hash(self) -> str:
        """The mesh's content hash (:func:`meshdmp.protocol.binary_parts.mesh_hash`: the
        SHA-256 of the geometry reply's body)."""
        if not self._hash:
            body = memoryview(self.geometry)[binary_parts.HEADER_SIZE:]
            self._hash = "sha256:" + hashlib.sha256(body).hexdigest()
        return self._hash

    @property
    def extent(self) -> float:
        """Largest bounding-box side, m."""
        from meshdmp.io import mesh_extent

        return mesh_extent(self.mesh.vertices)

    @property
    def warning(self) -> str | None:
        """The implausible-extent warning (:func:`meshdmp.io.extent_warning`), or None."""
        from meshdmp.io import extent_warning

        return extent_warning(self.extent, self.file_units, what=f"mesh {self.name!r}")

    def info(self) -> dict[str, Any]:
        """JSON-able description (the mesh's own ``info()`` plus name, source, units (of the
        served coordinates: always metres), ``file_units`` (the unit the file was read in and
        converted from), ``extent`` (largest bounding-box side, m), ``warning`` (an extent
        implausible for a workpiece, naming the likely unit; else null) and content hash)."""
        info = dict(self.mesh.info())
        info.update(name=self.name, source=self.source, units="m", file_units=self.file_units,
                    extent=self.extent, warning=self.warning, hash=self.hash)
        return info


@dataclass
class Catalog:
    """Per-process planning state: meshes, skill store, recently used skills, and the
    recording hooks (``recordings``: a :class:`meshdmp.server.recorder.WorkerRecordings`, or
    None when the server does not record)."""

    meshes: dict[str, MeshEntry]
    store: SQLStore
    server: str = "meshdmp"
    recordings: Any = None
    #: robot id -> :class:`meshdmp.cell.Cell` (``meshdmp serve --cell ID=FILE``)
    cells: dict[str, Any] = field(default_factory=dict)
    _skills: OrderedDict[str, tuple[Any, Any]] = field(default_factory=OrderedDict, repr=False)

    def mesh(self, name: str) -> MeshEntry:
        """The entry of a served mesh (NotFoundError names the served ones)."""
        try:
            return self.meshes[name]
        except KeyError:
            raise NotFoundError(f"mesh {name!r} is not served by {self.server}; it serves "
                                f"{', '.join(sorted(self.meshes)) or 'no meshes'}") from None

    def cell(self, robot: str) -> Any:
        """The cell of robot ``robot`` (NotFoundError names the known robots)."""
        try:
            return self.cells[robot]
        except KeyError:
            raise NotFoundError(
                f"robot {robot!r} has no cell on {self.server}; it knows "
                f"{', '.join(sorted(self.cells)) or 'no robots'} (start the server with "
                f"--cell {robot}=cell.toml)") from None

    def robot_of(self, req: messages.PlanRequest | messages.StreamStartRequest) -> str | None:
        """The robot a request is checked against: its ``robot``, else a stream's
        ``stream_id`` when that is a robot's id; None: no cell check."""
        if req.robot is not None:
            return req.robot
        sid = getattr(req, "stream_id", None)
        return sid if sid is not None and sid in self.cells else None

    def skill(self, skill_id: str) -> tuple[Any, Any]:
        """``(record, MeshDMP)`` of a stored skill (deserialised once, then cached).

        Skills never change once stored, but they can be deleted (possibly by another
        server sharing the store), so a cached skill is used only while it still exists.
        While the store is unreachable (a database restarting), a cached skill is used as it
        is: plans of loaded skills go on; an uncached one raises StoreUnavailableError.
        """
        from meshdmp import MeshDMP

        cached = self._skills.get(skill_id)
        if cached is not None:
            try:
                still_there = self.store.exists(skill_id, timeout=_EXISTS_TIMEOUT_S)
            except StoreUnavailableError:
                still_there = True  # unknown: serve what was loaded (never a failed plan)
            if still_there:
                self._skills.move_to_end(skill_id)
                return cached
        self._skills.pop(skill_id, None)
        record, params = self.store.get(skill_id)
        try:
            skill = MeshDMP.from_dict(params)
        except Exception as exc:
            raise SkillError(f"stored skill {skill_id!r} cannot be loaded: {exc}") from None
        self._skills[skill_id] = (record, skill)
        while len(self._skills) > SKILL_CACHE_SIZE:
            self._skills.popitem(last=False)
        return record, skill


# -- main-process handlers (cheap; no numerics) --------------------------------------------------

def handle_meshes(infos: dict[str, dict[str, Any]], mesh: str, req: messages.MeshesRequest,
                  server: str) -> dict[str, Any]:
    """Info of one served mesh (the queryable of ``meshdmp/v1/meshes/{mesh}``)."""
    if mesh not in infos:
        raise NotFoundError(f"mesh {mesh!r} is not served by {server}")
    return messages.ok_reply(server, mesh=infos[mesh])


def handle_skills_list(store: SQLStore, req: messages.SkillsListRequest,
                       server: str) -> dict[str, Any]:
    """Every stored skill (summaries, oldest first)."""
    return messages.ok_reply(server, skills=[r.to_dict() for r in store.list()])


def handle_skill_get(store: SQLStore, req: messages.SkillGetRequest, server: str) -> dict[str, Any]:
    """One skill: summary and parameters (``MeshDMP.to_dict()``)."""
    record, params = store.get(req.skill)
    return messages.ok_reply(server, skill=record.to_dict(), params=params)


def handle_skill_delete(store: SQLStore, req: messages.SkillDeleteRequest,
                        server: str) -> dict[str, Any]:
    """Delete one skill."""
    record = store.delete(req.skill)
    return messages.ok_reply(server, deleted=record.to_dict())


# -- worker-process handlers (numerics) ----------------------------------------------------------

def handle_geometry(cat: Catalog, mesh: str, req: messages.GeometryRequest) -> list[Any]:
    """A served mesh's geometry: a JSON reply (``units``, ``hash``, counts, ``bytes``) and
    the binary geometry (:func:`meshdmp.protocol.binary_parts.encode_geometry`)."""
    entry = cat.mesh(mesh)
    body = entry.geometry
    return [messages.ok_reply(cat.server, mesh=mesh, units="m", hash=entry.hash,
                         n_vertices=int(len(entry.mesh.vertices)),
                         n_faces=int(len(entry.mesh.faces)), encoding="binary",
                         bytes=len(body)), body]


def demonstration(entry: MeshEntry,
                  demo: messages.Demonstration) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t (n,), positions (n, 3))`` of a demonstration (built-ins generated on the mesh)."""
    if demo.builtin is None:
        assert demo.t is not None and demo.positions is not None  # FitRequest.check
        return demo.t, demo.positions
    from meshdmp import surfaces

    kwargs: dict[str, Any] = {"period": demo.builtin_period, "dt": demo.dt}
    kwargs["amplitude"] = demo.amplitude if demo.amplitude is not None else \
        surfaces.builtin_demo_amplitude(entry.mesh, demo.builtin_period,
                                        centred=demo.centre is not None)
    if demo.centre is not None:
        kwargs["centre"] = entry.mesh.project(demo.centre)
    return surfaces.figure8_demo(entry.mesh, **kwargs)


def handle_fit(cat: Catalog, mesh: str, req: messages.FitRequest) -> dict[str, Any]:
    """Fit a MeshDMP on ``mesh`` from the request's demonstration and store it.

    Reply: ``skill`` (summary with ``id``), ``rmse`` (m, reproduction error of the fit),
    ``period`` (s), ``seconds`` (fit time), ``demo`` (what the analysis of the recording
    found: :class:`meshdmp.demonstration.FitReport` as a dict).
    """
    from meshdmp import MeshDMP

    entry = cat.mesh(mesh)
    cat.store.check_available()  # a store known to be down: say so before fitting
    t, X = demonstration(entry, req.demo)
    kwargs: dict[str, Any] = {k: v for k, v in (("n_basis", req.n_basis), ("alpha", req.alpha),
                                                ("frame", req.frame)) if v is not None}
    given = req.demo.period if req.demo.builtin is None else None  # a built-in is one period
    t0 = time.perf_counter()
    skill = MeshDMP(**kwargs).fit(entry.mesh, t, X, period=given)
    seconds = time.perf_counter() - t0
    rmse = _finite_or_none(getattr(skill, "rmse_", None))
    period = _finite_or_none(getattr(skill, "period_", None))
    record = cat.store.add(skill.to_dict(), mesh=mesh, name=req.name, rmse=rmse, period=period,
                           n_basis=getattr(skill, "n_basis", kwargs.get("n_basis")))
    if cat.recordings is not None:
        cat.recordings.fit(entry, t, X, record.to_dict())
    report = skill.fit_report_
    assert report is not None  # set by fit
    return messages.ok_reply(cat.server, skill=record.to_dict(), rmse=rmse, period=period,
                        seconds=seconds, demo=report.to_dict())


def _finite_or_none(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class Plan:
    """A planned trajectory with its set-point orientations (arrays of length n), and the
    tool clearance summary (``ClearanceReport.to_dict()``) when the request gave a tool.

    ``normals`` are the smooth normal field the tool axis follows; ``report`` holds the
    reply fields ``peaks``, ``limits``, ``tool_orientation`` and ``time_scaling``."""

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    normals: np.ndarray
    hit_boundary: np.ndarray
    centres: np.ndarray
    orientations: np.ndarray | None
    skill: str
    mesh: str
    dt: float
    seconds: float
    clearance: dict[str, Any] | None = None
    report: dict[str, Any] = field(default_factory=dict)


#: time scaling: slow down by this much more than the peaks ask (the filter's lag and the
#: sampling move the peaks a little); at most this many re-plans
_SCALING_MARGIN = 1.01
_SCALING_ROUNDS = 4


def _roll(entry: MeshEntry, skill: Any, req: messages.PlanRequest | messages.StreamStartRequest,
          period: float) -> tuple[Any, Any, Any, Any]:
    """One rollout at ``period`` with its tool orientation and motion peaks."""
    from meshdmp.limits import motion_peaks
    from meshdmp.orientation import tool_orientation

    centre: Any = req.centre if req.centre_path is None else req.centre_path
    traj = skill.rollout(entry.mesh, start=req.start, centre=centre, duration=req.duration,
                         dt=req.dt, period=period)
    n = len(traj.t)
    if n == 0:
        raise SkillError("the rollout produced no samples; use a longer duration")
    normals = entry.mesh.smooth_normals(traj.faces, traj.bary)
    # a fixed centre repeats the motion every period: start the filter in its periodic state
    cycle = int(round(period / req.dt))
    warm = cycle if req.centre_path is None and cycle <= n else 0
    tool = tool_orientation(traj.positions, normals, req.dt, cutoff_hz=req.cutoff_hz,
                            max_curvature=req.max_tool_curvature, warm_up=warm)
    peaks = motion_peaks(traj.t, traj.positions, tool.quaternions, traj.velocities)
    return traj, normals, tool, peaks


def plan(cat: Catalog, mesh: str, req: messages.PlanRequest | messages.StreamStartRequest) -> Plan:
    """Roll the skill out on ``mesh`` as the request says (shared by plan and stream).

    With ``req.tool``, the tool body is checked against the mesh along the plan
    (:func:`meshdmp.clearance.check_plan`, oriented by the set-point quaternions); a plan
    that gouges or collides raises :class:`~meshdmp.errors.ToolClearanceError` (error code
    ``gouging``) unless ``req.allow_gouge``.

    The tool axis follows the mesh's smooth normal field
    (:meth:`meshdmp.Mesh.smooth_normals`; :func:`meshdmp.orientation.tool_orientation`).
    The plan's motion peaks (:func:`meshdmp.limits.motion_peaks`) are checked against
    ``req.limits`` (default: the bridge's default limits): over them, the plan raises
    :class:`~meshdmp.errors.LimitExceededError` (code ``limits``, naming the limit and the
    sample), or with ``req.time_scaling`` is rolled out again with the phase slowed
    (period times :meth:`~meshdmp.limits.MotionLimits.time_scale`, a few rounds) until it
    fits, and says so in ``report["time_scaling"]``.

    For a request naming a robot (``req.robot``, or a stream whose ``stream_id`` is a
    robot's id: :meth:`Catalog.robot_of`), the plan is checked against that robot's cell
    (:func:`meshdmp.preflight.preflight`: reach as one joint path, joint position and speed
    limits, the links clear of the part, the approach from home); a plan the arm cannot
    execute raises :class:`~meshdmp.errors.UnreachableError` (code ``unreachable``) or
    :class:`~meshdmp.errors.CollisionError` (``collision``); with ``req.time_scaling`` a plan
    refused only for the joint speeds is slowed down by the speed excess (a few rounds) and
    checked again. The orientations are turned by the chosen tool spin and
    ``report["cell"]`` carries the margins.
    """
    from meshdmp.limits import MotionLimits

    entry = cat.mesh(mesh)
    _, skill = cat.skill(req.skill)
    limits = req.limits if req.limits is not None else MotionLimits()
    period = float(skill.period_ if req.period is None else req.period)
    t0 = time.perf_counter()
    traj, normals, tool, peaks = _roll(entry, skill, req, period)
    scaling = None
    if limits.violations(peaks):
        what = f"the plan of skill {req.skill} on {mesh} (period {period:.4g} s)"
        if not req.time_scaling:
            limits.check(peaks, what=what)
        factor, before = 1.0, peaks
        for _ in range(_SCALING_ROUNDS):
            factor *= limits.time_scale(peaks) * _SCALING_MARGIN
            traj, normals, tool, peaks = _roll(entry, skill, req, period * factor)
            if not limits.violations(peaks):
                break
        else:
            limits.check(peaks, what=f"{what}, even slowed down {factor:.4g}x,")
        scaling = {"factor": factor, "period": period * factor, "period_before": period,
                   "peaks_before": before.to_dict(),
                   "what": f"the phase runs {factor:.4g}x slower (period {period:.4g} s -> "
                           f"{period * factor:.4g} s) so that the peaks fit the limits; the "
                           "duration is unchanged"}
    n = len(traj.t)
    quaternions = tool.quaternions
    cell_report = None
    robot = cat.robot_of(req)
    if robot is not None:
        from meshdmp.errors import UnreachableError
        from meshdmp.preflight import preflight, spin_orientations

        cell = cat.cell(robot)
        for attempt in range(_SCALING_ROUNDS + 1):
            try:
                checked = preflight(cell, mesh, entry.mesh, traj.t, traj.positions,
                                    tool.quaternions, robot=robot, spin=req.spin)
                break
            except UnreachableError as exc:
                refused = exc.report.get("refused") or {}
                if not req.time_scaling or refused.get("what") != "speed" or \
                        attempt == _SCALING_ROUNDS:
                    raise
                # too fast for the arm's joints: slow the phase by the speed excess
                before = scaling["factor"] if scaling else 1.0
                factor = before * float(refused["speed_fraction"]) / \
                    cell.limits.speed_fraction * _SCALING_MARGIN
                traj, normals, tool, peaks = _roll(entry, skill, req, period * factor)
                scaling = {"factor": factor, "period": period * factor,
                           "period_before": period,
                           "peaks_before": (scaling or {}).get("peaks_before",
                                                               peaks.to_dict()),
                           "what": f"the phase runs {factor:.4g}x slower (period "
                                   f"{period:.4g} s -> {period * factor:.4g} s) so that the "
                                   f"joint speeds of {robot} fit its cell (and the peaks the "
                                   "limits); the duration is unchanged"}
        quaternions = spin_orientations(tool.quaternions, checked.spin)
        cell_report = checked.to_dict()
    seconds = time.perf_counter() - t0
    quats = quaternions if req.orientation else None
    clearance = None
    if req.tool is not None:
        clearance = _clearance(entry, traj, normals, quats, req)
    centres = getattr(traj, "centres", None)
    report = {"peaks": peaks.to_dict(), "limits": limits.to_dict(),
              "tool_orientation": tool.summary(traj.t), "time_scaling": scaling}
    if cell_report is not None:
        report["cell"] = cell_report
    return Plan(t=np.asarray(traj.t, float), positions=np.asarray(traj.positions, float),
                velocities=np.asarray(traj.velocities, float),
                normals=np.asarray(normals, float),
                hit_boundary=np.asarray(traj.hit_boundary, bool),
                centres=np.asarray(centres if centres is not None
                                   else np.full((n, 3), np.nan), float),
                orientations=quats, skill=req.skill, mesh=mesh, dt=req.dt, seconds=seconds,
                clearance=clearance, report=report)


def _clearance(entry: MeshEntry, traj: Any, normals: np.ndarray, quats: np.ndarray | None,
               req: messages.PlanRequest | messages.StreamStartRequest) -> dict[str, Any]:
    """The request's tool checked along the plan: the report summary (raises if refused)."""
    from meshdmp.clearance import ToolBody, check_plan

    spec = req.tool
    assert spec is not None  # called only for a request with a tool
    tool = ToolBody(radius=spec.radius, length=spec.length, tip_length=spec.tip_length,
                    tolerance=spec.tolerance)
    t0 = time.perf_counter()
    report = check_plan(entry.mesh, positions=traj.positions, normals=normals,
                        orientations=quats, tool=tool, every=spec.every,
                        allow_gouging=req.allow_gouge, allow_collisions=req.allow_gouge)
    return {**report.to_dict(), "seconds": time.perf_counter() - t0}


def handle_plan(cat: Catalog, mesh: str, req: messages.PlanRequest,
                part_samples: int | None = None) -> list[Any]:
    """Plan a trajectory; the reply is split in parts of ``part_samples`` samples.

    JSON (``req.encoding`` ``"json"``): every part carries ``part``, ``parts``, ``offset``
    (index of its first sample), ``n`` (total samples) and the arrays ``t`` (s),
    ``positions`` (m), ``velocities`` (m/s), ``normals``, ``orientations`` (xyzw, if
    requested), ``hit_boundary``, ``centres`` (m) for its samples. Binary: one JSON reply
    (the report, ``parts`` binary parts following) and the binary parts (bytes,
    :func:`meshdmp.protocol.binary_parts.encode_plan_parts`).
    """
    p = plan(cat, mesh, req)
    n = len(p.t)
    if req.encoding == "binary":
        moving = bool(np.isfinite(p.centres).all())
        blobs = binary_parts.encode_plan_parts(p.t, p.positions, p.orientations, p.normals,
                                     p.velocities, p.hit_boundary,
                                     p.centres if moving else None,
                                     part_samples or binary_parts.PLAN_PART_SAMPLES)
        head: dict[str, Any] = dict(mesh=mesh, skill=p.skill, encoding="binary",
                                    parts=len(blobs), n=n, dt=p.dt, seconds=p.seconds)
        if p.clearance is not None:
            head["clearance"] = p.clearance
        head.update(p.report)
        if cat.recordings is not None:
            cat.recordings.plan(cat.mesh(mesh), p)
        return [messages.ok_reply(cat.server, **head), *blobs]
    part_samples = part_samples or messages.PLAN_PART_SAMPLES
    parts = max(1, math.ceil(n / part_samples))
    replies = []
    for i in range(parts):
        s = slice(i * part_samples, min(n, (i + 1) * part_samples))
        body: dict[str, Any] = dict(
            mesh=mesh, skill=p.skill, part=i, parts=parts, offset=s.start, n=n, dt=p.dt,
            seconds=p.seconds, t=p.t[s].tolist(), positions=p.positions[s].tolist(),
            velocities=p.velocities[s].tolist(), normals=p.normals[s].tolist(),
            hit_boundary=p.hit_boundary[s].tolist(),
            centres=None if not np.isfinite(p.centres).all() else p.centres[s].tolist())
        if p.orientations is not None:
            body["orientations"] = p.orientations[s].tolist()
        if p.clearance is not None:
            body["clearance"] = p.clearance
        body.update(p.report)
        replies.append(messages.ok_reply(cat.server, **body))
    if cat.recordings is not None:
        cat.recordings.plan(cat.mesh(mesh), p)
    return replies


def stream_records(cat: Catalog, mesh: str,
                   req: messages.StreamStartRequest) -> tuple[np.ndarray, dict[str, Any]]:
    """Plan a stream: all its set-point records, and what the stream header needs."""
    if req.rate_hz is None or req.chunk_size is None or req.lead_s is None:
        req = req.with_defaults()
    assert req.rate_hz is not None and req.lead_s is not None  # with_defaults sets them
    p = plan(cat, mesh, req)
    n = len(p.t)
    t_ns = np.round(np.arange(n) * (1e9 / req.rate_hz)).astype(np.int64)
    records = setpoints.setpoint_records(0, t_ns, p.positions, p.orientations, p.normals,
                                  p.velocities, hit_boundary=p.hit_boundary, last=True)
    meta = dict(stream_id=req.stream_id, mesh=mesh, mesh_hash=cat.mesh(mesh).hash,
                skill=p.skill, rate_hz=req.rate_hz,
                chunk_size=req.chunk_size, lead_ns=int(round(req.lead_s * 1e9)),
                delay_s=req.delay_s, n_setpoints=n, plan_seconds=p.seconds,
                clearance=p.clearance, report=p.report)
    return records, meta


def warm_centres(entry: MeshEntry, req: messages.WarmupRequest) -> list[Any]:
    """Surface points to warm: the request's centres, then its path every ``spacing``."""
    points: list[Any] = []
    if req.centres is not None:
        points.extend(entry.mesh.project(c) for c in req.centres)
    if req.path is not None:
        P = req.path
        spacing = req.spacing or 0.02 * float(entry.mesh.diagonal)
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        count = max(int(np.ceil(s[-1] / spacing)) + 1, 2) if s[-1] > 0 else 1
        if count > messages.MAX_WARM_CENTRES:
            raise MessageTooLargeError(
                f"warm-up request: the path needs {count} centres at spacing {spacing:g}, "
                f"over the limit of {messages.MAX_WARM_CENTRES}; use a larger 'spacing'")
        u = np.linspace(0.0, s[-1], count)
        pts = np.column_stack([np.interp(u, s, P[:, k]) for k in range(3)])
        points.extend(entry.mesh.project(p) for p in pts)
    return points


def handle_warmup(cat: Catalog, mesh: str, req: messages.WarmupRequest,
                  progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Build the geodesic structures for the request's centres; reply with cache statistics.

    ``progress(done, total)`` is called after each centre.
    """
    entry = cat.mesh(mesh)
    centres = warm_centres(entry, req)
    t0 = time.perf_counter()
    for i, c in enumerate(centres):
        entry.cache.get(c, req.radius)
        if progress is not None:
            progress(i + 1, len(centres))
    stats = entry.cache.stats()
    return messages.ok_reply(cat.server, type="result", mesh=mesh, centres=len(centres),
                        seconds=time.perf_counter() - t0,
                        stats=stats.to_dict() if hasattr(stats, "to_dict") else dict(stats))
