"""The operator's page (``meshdmp gui``): pick the centre and the start on the part, preview,
run, watch (paper §IV-B).

A `viser <https://viser.studio>`_ page served by this process, which is an ordinary client
of the planning service: every action is a query on the documented keys
(protocol/README.md) through :class:`~meshdmp.client.client.Client`, with this session's
credentials (``--zenoh-config``), so the page can do exactly what its identity may do. The
page's state is shared: every browser that opens it sees the same part, markers and path.

The page's parts: this module is the page (:class:`OperatorPage`: layout, callbacks, the
health thread, the stream follower); what it shows of a plan is
:mod:`meshdmp.client.plan_preview` (colours, speeds, the bridge's verdict, the text), the part
it draws :mod:`meshdmp.client.served_part` (:func:`load_part`). Both are importable from here.
The page stays one module (about 640 lines): every method of :class:`OperatorPage` works on
the same viser handles, state and lock, and split across files they would only be read
together.

What the operator does:

* choose a served mesh (the meshes list) and a stored skill (the skills list), or fit a new
  skill from the server's built-in figure-8 or from a demonstration CSV (``t,x,y,z``)
  uploaded in the page;
* click on the part: the first click sets the centre, the next the start (the start's
  distance to the centre sets the pattern's size, as in ``meshdmp rollout``); with a moving
  centre a third click sets where the centre goes, at the given speed;
* **Preview** plans through the service and draws the path on the part, coloured by what
  the plan reports: boundary hits (red), tool gouging (magenta), speed against the bridge's
  limits (green at rest, yellow at the limit, orange beyond);
* **Run** streams the motion to a bridge (the stream id is the robot's id, as the access
  control names bridges) and moves a marker along the commanded pose (orange), and along
  the followed pose (green) when the bridge publishes its state; **Stop** stops it; the
  stream's report (received, gaps, lateness) is shown at the end.

Errors of the service (refusals, no server, access control, timeouts) are shown in the
page, never raised into the page server. A health thread watches the servers' liveliness
tokens: when the service goes away the page says so, and when it is back the page reloads
the lists and says how long it was gone.

The page draws the part from the server's geometry reply (``meshdmp/v1/geometry/{mesh}``:
binary vertices and faces, checked against the content hash the meshes list carries), so a
page on another machine than the server, with no access to its files, shows a file-based part
as it is planned on. A ``mesh_files`` entry (``--mesh-file NAME=PATH``) reads a local copy
instead, refused unless its hash is the server's; a server without the geometry key (before
issue 20) is answered from the mesh's ``source``, checked against its vertex and face counts.
"""

from __future__ import annotations

import functools
import os
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshdmp.demonstration import read_demo_csv
from meshdmp.errors import MeshDMPError, NoServerError, RequestRefusedError
from meshdmp.picking import first_hit
from meshdmp.protocol import setpoints

from .bridge import BridgeConfig
from .client import Client
from .plan_preview import (
    MAX_SEGMENTS,
    cell_summary,
    gouging_samples,
    path_colours,
    path_segments,
    plan_speeds,
    preview_text,
    step_limits,
)
from .served_part import load_part

__all__ = [
    "HEALTH_PERIOD_S",
    "LIVE_RATE_HZ",
    "MAX_SEGMENTS",
    "OperatorPage",
    "PageState",
    "cell_summary",
    "load_part",
    "main",
    "path_colours",
    "plan_speeds",
]

#: how often the health thread looks for the servers' liveliness tokens (s)
HEALTH_PERIOD_S = 1.0
#: the commanded-pose marker moves at most this often (Hz)
LIVE_RATE_HZ = 20.0
_NEXT_CLICK = ("centre", "start", "centre end")


@dataclass
class PageState:
    """What the operator has chosen (shared by every browser on the page).

    Attributes
    ----------
    mesh : str or None
        Name of the chosen mesh.
    centre, start, centre_end : ndarray, shape (3,), or None
        Clicked surface points (m); ``centre_end`` is the moving centre's target.
    last_click : ndarray, shape (3,), or None
        The surface point of the last click, whatever it set.
    plan : PlannedTrajectory or None
        The last preview.
    """

    mesh: str | None = None
    centre: np.ndarray | None = None
    start: np.ndarray | None = None
    centre_end: np.ndarray | None = None
    last_click: np.ndarray | None = None
    plan: Any = None
    skills: dict[str, str] = field(default_factory=dict)  # dropdown label -> skill id


class OperatorPage:
    """The page: a viser server driving a :class:`~meshdmp.client.client.Client`.

    Parameters
    ----------
    client : Client
        Session to the planning service (this page's identity).
    host, port : str, int
        Where the page is served (default 127.0.0.1:8080; a busy port moves to the next
        free one: read :attr:`port`).
    mesh_files : mapping, optional
        ``{mesh name: path}`` for meshes whose source this process cannot read as is.
    robot : str
        Default robot (bridge) id to run on.
    health_period : float
        Seconds between liveliness checks of the servers.
    """

    def __init__(self, client: Any, *, host: str = "127.0.0.1", port: int = 8080,
                 mesh_files: Mapping[str, str] | None = None, robot: str = "robot1",
                 units: str = "m",
                 health_period: float = HEALTH_PERIOD_S) -> None:
        import viser

        self.client = client
        self.mesh_files = dict(mesh_files or {})
        self.units = units
        self.state = PageState()
        self.mesh: Any = None
        self.infos: dict[str, dict[str, Any]] = {}
        self.service_up: bool | None = None
        self.gone_since: float | None = None
        self.stream_report: Any = None
        self._busy = threading.Lock()
        self._closing = threading.Event()
        self._running_stream: str | None = None
        self.viser = viser.ViserServer(host=host, port=port, label="meshdmp", verbose=False)
        self.viser.scene.set_up_direction("+z")
        self._build_gui(robot, BridgeConfig())
        self.viser.scene.on_click()(self._guard("click", self._on_click, busy=False))
        self._health = threading.Thread(target=self._watch_health, args=(health_period,),
                                        name="meshdmp-gui-health", daemon=True)
        self._health.start()

    # -- life cycle ---------------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The port the page is served on."""
        return int(self.viser.get_port())

    @property
    def url(self) -> str:
        return f"http://{self.viser.get_host()}:{self.port}/"

    def close(self) -> None:
        """Stop the health thread and the page server (the client is the caller's)."""
        self._closing.set()
        self._health.join(timeout=5.0)
        self.viser.stop()

    def __enter__(self) -> OperatorPage:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- layout -------------------------------------------------------------------------------
    def _build_gui(self, robot: str, limits: Any) -> None:
        gui = self.viser.gui
        self.md_service = gui.add_markdown("**Service:** looking for servers ...")
        self.md_message = gui.add_markdown("")
        with gui.add_folder("Part and skill"):
            self.dd_mesh = gui.add_dropdown("Mesh", ("(none)",))
            self.dd_skill = gui.add_dropdown("Skill", ("(none)",))
            self.bt_refresh = gui.add_button("Refresh lists")
            self.num_fit_period = gui.add_number("Pattern period (s)", 2.0, min=0.05, max=60.0,
                                                 step=0.05)
            self.dd_frame = gui.add_dropdown("Forcing frame (fit)", ("centre", "velocity"))
            self.bt_fit_builtin = gui.add_button("Fit the built-in figure-8")
            self.up_demo = gui.add_upload_button("Fit from a demonstration CSV",
                                                 mime_type="text/csv")
        with gui.add_folder("Motion"):
            self.bg_next = gui.add_button_group("Next click sets", _NEXT_CLICK)
            self.md_points = gui.add_markdown("Click on the part to set the centre.")
            self.num_period = gui.add_number("Cycle period (s, 0: the skill's)", 0.0, min=0.0,
                                             max=600.0, step=0.1)
            self.num_duration = gui.add_number("Duration (s)", 10.0, min=0.01, max=600.0,
                                               step=0.5)
            self.cb_moving = gui.add_checkbox("Moving centre", False)
            self.num_centre_speed = gui.add_number("Centre speed (m/s)", 0.01, min=1e-4,
                                                   max=1.0, step=0.001)
            self.cb_scale = gui.add_checkbox("Slow down to fit the limits", False)
            self.cb_tool = gui.add_checkbox("Check tool clearance", False)
            self.num_tool_radius = gui.add_number("Tool radius (m)", 0.02, min=1e-4, max=1.0,
                                                  step=0.001)
        with gui.add_folder("Preview"):
            self.num_max_speed = gui.add_number("Bridge max speed (m/s)", limits.max_speed,
                                                min=1e-3, max=100.0, step=0.1)
            self.num_max_ang = gui.add_number("Bridge max angular speed (rad/s)",
                                              limits.max_angular_speed, min=1e-3, max=1000.0,
                                              step=0.5)
            self.bt_preview = gui.add_button("Preview")
            self.md_preview = gui.add_markdown("")
        with gui.add_folder("Run"):
            self.tx_robot = gui.add_text("Robot (bridge) id", robot)
            self.cb_cell = gui.add_checkbox("Plan for the robot's cell (serve --cell)", False)
            self.bt_run = gui.add_button("Run", color="green")
            self.bt_stop = gui.add_button("Stop", color="red")
            self.md_run = gui.add_markdown("")
        with gui.add_folder("Admin", expand_by_default=False):
            self.bt_warmup = gui.add_button("Warm up the cache at the centre")
        self.dd_mesh.on_update(self._guard("mesh", lambda ev: self._select_mesh(
            self.dd_mesh.value), busy=False))
        self.bt_refresh.on_click(self._guard("refresh", lambda ev: self.refresh(), busy=False))
        self.bt_fit_builtin.on_click(self._guard("fit", lambda ev: self._fit_builtin()))
        self.up_demo.on_upload(self._guard("fit", lambda ev: self._fit_csv(self.up_demo.value)))
        self.bt_preview.on_click(self._guard("preview", lambda ev: self.preview()))
        self.bt_run.on_click(self._guard("run", lambda ev: self.run()))
        self.bt_stop.on_click(self._guard("stop", lambda ev: self.stop(), busy=False))
        self.bt_warmup.on_click(self._guard("warm-up", lambda ev: self.warmup()))

    # -- messages -----------------------------------------------------------------------------
    def say(self, text: str, error: bool = False) -> None:
        """Show ``text`` in the page's message line (and as a notification if an error)."""
        self.md_message.content = ("**Error:** " if error else "") + text
        if error:
            for c in list(self.viser.get_clients().values()):
                try:
                    c.add_notification("meshdmp", text, color="red", auto_close_seconds=8.0)
                except Exception:  # a browser that just went away
                    pass

    def _guard(self, what: str, fn: Callable[[Any], None], busy: bool = True) -> Callable:
        """Wrap a page callback: errors go to the page; service actions run one at a time."""

        @functools.wraps(fn)
        def wrapped(event: Any) -> None:
            if busy and not self._busy.acquire(blocking=False):
                self.say(f"{what}: the page is busy with another request; try again in a "
                         "moment", error=True)
                return
            try:
                fn(event)
            except NoServerError as exc:
                self.say(f"{what}: {exc}", error=True)
            except MeshDMPError as exc:
                self.say(f"{what}: {exc}", error=True)
            except Exception as exc:  # never a dead page
                self.say(f"{what}: unexpected {type(exc).__name__}: {exc}", error=True)
            finally:
                if busy:
                    self._busy.release()

        return wrapped

    # -- service health -----------------------------------------------------------------------
    def _watch_health(self, period: float) -> None:
        while not self._closing.is_set():
            try:
                alive = self.client.servers(timeout=min(period, 1.0))
            except Exception:
                alive = []
            self._health_changed(alive)
            self._closing.wait(period)

    def _health_changed(self, alive: list[str]) -> None:
        now = time.time()
        if alive:
            back = self.service_up is False
            self.service_up = True
            text = f"**Service:** up ({', '.join(alive)})"
            if back and self.gone_since is not None:
                text += (f" — it was gone for {now - self.gone_since:.1f} s (since "
                         f"{time.strftime('%H:%M:%S', time.localtime(self.gone_since))}) "
                         "and is back")
                self.gone_since = None
            if back or not self.infos:
                self.md_service.content = text
                try:
                    self.refresh()
                except Exception as exc:
                    self.say(f"refresh: {exc}", error=True)
            elif not self.md_service.content.startswith("**Service:** up"):
                self.md_service.content = text
        else:
            if self.service_up is not False:
                self.gone_since = now
            self.service_up = False
            self.md_service.content = (
                "**Service:** gone — no planning server is reachable since "
                f"{time.strftime('%H:%M:%S', time.localtime(self.gone_since))} "
                f"({now - (self.gone_since or now):.0f} s); the page reconnects by itself when one is "
                "back")

    # -- lists --------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Reload the meshes and skills lists from the service."""
        meshes = self.client.meshes()
        self.infos = {m["name"]: m for m in meshes}
        names = tuple(sorted(self.infos)) or ("(none)",)
        self.dd_mesh.options = names
        if self.state.mesh in self.infos:
            self.dd_mesh.value = self.state.mesh  # type: ignore[misc]  # viser: settable
        elif self.infos:
            self.dd_mesh.value = names[0]  # type: ignore[misc]  # viser: settable
            self._select_mesh(names[0])
        self._refresh_skills()

    def _refresh_skills(self, select: str | None = None) -> None:
        skills = self.client.skills()
        labels = {f"{s['id']} {s['name'] or ''} ({s['mesh']})".strip(): s["id"] for s in skills}
        self.state.skills = labels
        current = self.skill_id()
        self.dd_skill.options = tuple(labels) or ("(none)",)
        want = select or current
        for label, sid in labels.items():
            if sid == want:
                self.dd_skill.value = label  # type: ignore[misc]  # viser: settable
                break
        else:
            if labels:
                self.dd_skill.value = list(labels)[-1]  # type: ignore[misc]  # the newest

    def skill_id(self) -> str | None:
        """Id of the chosen skill (None if none)."""
        return self.state.skills.get(self.dd_skill.value)

    def _fit_builtin(self) -> None:
        if self.state.mesh is None:
            raise MeshDMPError("choose a mesh first")
        rep = self.client.fit(self.state.mesh, period=float(self.num_fit_period.value),
                              name="figure-8", frame=self.dd_frame.value)
        self._fitted(rep)

    def _fit_csv(self, upload: Any) -> None:
        """Fit from an uploaded ``t,x,y,z`` CSV (one period on the chosen mesh)."""
        if self.state.mesh is None:
            raise MeshDMPError("choose a mesh first")
        path = _demo_csv_tempfile(upload.content)
        try:
            t, X = read_demo_csv(path)
        except MeshDMPError as exc:
            raise MeshDMPError(str(exc).replace(path, upload.name or "the upload")) from None
        finally:
            os.unlink(path)
        name = os.path.splitext(os.path.basename(upload.name or "demonstration"))[0][:64]
        self._fitted(self.client.fit(self.state.mesh, t, X, name=name,
                                     frame=self.dd_frame.value))

    def _fitted(self, rep: dict[str, Any]) -> None:
        sk = rep["skill"]
        self._refresh_skills(select=sk["id"])
        self.say(f"fitted skill {sk['id']} on {sk['mesh']} by {rep['server']}: period "
                 f"{rep['period']:.3f} s, reproduction RMSE {rep['rmse']:.3g} m")

    # -- the part -----------------------------------------------------------------------------
    def _select_mesh(self, name: str) -> None:
        if name not in self.infos or name == self.state.mesh and self.mesh is not None:
            return
        mesh = load_part(self.infos[name], self.mesh_files, self.client, units=self.units)
        self.mesh, self.state = mesh, PageState(mesh=name, skills=self.state.skills)
        scene = self.viser.scene
        scene.add_mesh_simple("/part", mesh.vertices.astype(np.float32),
                              mesh.faces.astype(np.uint32), color=(150, 160, 178),
                              side="double", flat_shading=False)
        for n in ("/plan", "/markers", "/live"):
            scene.remove_by_name(n)
        self.frame_camera()
        self._show_points()
        self.say(f"mesh {name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, "
                 f"diagonal {mesh.diagonal:.3g} m, mean edge {mesh.mean_edge_length:.3g} m")

    def frame_camera(self, clients: Sequence[Any] | None = None) -> None:
        """Point every browser's camera (and "reset view") at the whole part."""
        lo, hi = self.mesh.vertices.min(axis=0), self.mesh.vertices.max(axis=0)
        c = (lo + hi) / 2
        eye = c + self.mesh.diagonal * np.array([0.35, -0.75, 0.7])
        init = self.viser.initial_camera
        init.look_at, init.position, init.up = tuple(c), tuple(eye), (0.0, 0.0, 1.0)
        for client in clients or list(self.viser.get_clients().values()):
            client.camera.up_direction = (0.0, 0.0, 1.0)
            client.camera.position = tuple(eye)  # moves look_at along: set it after
            client.camera.look_at = tuple(c)

    def _marker_radius(self) -> float:
        return max(0.012 * self.mesh.diagonal, 0.5 * self.mesh.mean_edge_length)

    def _on_click(self, event: Any) -> None:
        if self.mesh is None:
            return
        hit = first_hit(self.mesh, event.ray_origin, event.ray_direction)
        if hit is None:
            self.say("that click missed the part; click on the surface")
            return
        p = np.asarray(hit.position, float)
        self.state.last_click = p
        which = self.bg_next.value
        if which == "centre":
            self.state.centre = p
            nxt = "start"
        elif which == "start":
            self.state.start = p
            nxt = "centre end" if self.cb_moving.value else "centre"
        else:
            self.state.centre_end = p
            nxt = "centre"
        self.bg_next.value = nxt  # type: ignore[misc]  # viser: settable
        self._show_points()

    def _show_points(self) -> None:
        s, scene, r = self.state, self.viser.scene, self._marker_radius()
        lines = []
        for name, p, colour in (("centre", s.centre, (30, 90, 230)),
                                ("start", s.start, (240, 150, 0)),
                                ("centre end", s.centre_end, (120, 60, 200))):
            node = "/markers/" + name.replace(" ", "_")
            if p is None:
                scene.remove_by_name(node)
                continue
            scene.add_icosphere(node, radius=r, color=colour, position=tuple(p))
            lines.append(f"{name}: ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m")
        if s.centre is not None and s.start is not None:
            lines.append(f"start distance {np.linalg.norm(s.start - s.centre):.4f} m (chord; "
                         "sets the pattern's size)")
        self.md_points.content = "  \n".join(lines) or "Click on the part to set the centre."

    # -- requests -----------------------------------------------------------------------------
    def _motion(self) -> dict[str, Any]:
        """The plan fields the page's controls give (start, centre or centre path, ...)."""
        s = self.state
        if self.state.mesh is None or self.mesh is None:
            raise MeshDMPError("choose a mesh first")
        skill = self.skill_id()
        if skill is None:
            raise MeshDMPError("no skill: fit one (built-in figure-8 or a demonstration CSV)")
        kw: dict[str, Any] = {"start": s.start, "duration": float(self.num_duration.value)}
        if self.num_period.value and self.num_period.value > 0:
            kw["period"] = float(self.num_period.value)
        if self.cb_moving.value:
            if s.centre is None or s.centre_end is None:
                raise MeshDMPError("a moving centre needs the centre and its end point: click "
                                   "the centre, the start, then where the centre goes")
            length = float(np.linalg.norm(s.centre_end - s.centre))
            travel = max(length / float(self.num_centre_speed.value), 1e-3)
            kw["centre_path"] = (np.array([0.0, travel]), np.stack([s.centre, s.centre_end]))
        else:
            kw["centre"] = s.centre
        if self.cb_tool.value:
            kw["tool"] = {"radius": float(self.num_tool_radius.value)}
        # the server checks the plan against the bridge's limits set on this page
        kw["limits"] = {"max_speed": float(self.num_max_speed.value),
                        "max_angular_speed": float(self.num_max_ang.value)}
        if self.cb_scale.value:
            kw["time_scaling"] = True
        if self.cb_cell.value:
            kw["robot"] = self.tx_robot.value.strip()
        return {"mesh": self.state.mesh, "skill": skill, **kw}

    def preview(self) -> Any:
        """Plan through the service and draw the path; returns the plan (raises if refused,
        after drawing what was refused when it can)."""
        try:
            return self._preview()
        except Exception as exc:
            if self.md_preview.content == "planning ...":
                self.md_preview.content = f"**Error:** {exc}"
            raise

    def _preview(self) -> Any:
        m = self._motion()
        self.md_preview.content = "planning ..."
        dt = max(0.001, m["duration"] / 100_000)
        # steps are limited per 1 kHz set-point; the preview may be coarser
        m["limits"] = {**m["limits"], **step_limits(dt)}
        mesh, skill = m.pop("mesh"), m.pop("skill")
        try:
            traj = self.client.plan(mesh, skill, dt=dt, **m)
            refused = None
        except RequestRefusedError as exc:
            if exc.code not in ("gouging", "limits"):
                self.viser.scene.remove_by_name("/plan")
                self.md_preview.content = f"**Refused** ({exc.code}): {exc.server_message}"
                raise
            # draw what was refused: the same plan, neither gouging nor limits refused
            refused = exc
            m["limits"] = {k: 1e6 for k in ("max_speed", "max_angular_speed", "max_jump",
                                            "max_angle_jump")}  # the protocol's largest
            try:
                traj = self.client.plan(mesh, skill, dt=dt, **{**m, "allow_gouge": True})
            except MeshDMPError as again:
                self.md_preview.content = (f"**Refused** ({exc.code}): {exc.server_message} "
                                           f"(and it cannot be drawn: {again})")
                raise exc from None
        self.state.plan = traj
        self._draw_plan(traj, refused)
        return traj

    def _draw_plan(self, traj: Any, refused: Any) -> None:
        speed, ang = plan_speeds(traj)
        vmax, wmax = float(self.num_max_speed.value), float(self.num_max_ang.value)
        rgb = path_colours(speed, ang, traj.hit_boundary, gouging_samples(traj), vmax, wmax)
        seg, col = path_segments(traj, rgb, 0.15 * self.mesh.mean_edge_length)
        self.viser.scene.add_line_segments("/plan/path", seg, col, thickness=4.0,
                                           thickness_units="screen")
        self.md_preview.content = preview_text(traj, speed, ang, vmax, wmax, refused)

    def run(self) -> None:
        """Stream the motion to the robot id's bridge (returns once started; a thread
        follows the stream and shows its report)."""
        m = self._motion()
        robot = self.tx_robot.value.strip()
        if self._running_stream is not None:
            raise MeshDMPError(f"a stream is already running on {self._running_stream}; stop "
                               "it first")
        rx = self.client.open_stream(robot)
        try:
            rep = self.client.start_stream(m.pop("mesh"), m.pop("skill"), stream_id=robot, **m)
            rx.use_header(setpoints.StreamHeader.from_dict(rep["header"]))
        except BaseException:
            rx.close()
            raise
        self._running_stream = robot
        self.stream_report = None
        h = rx.report.header
        self.md_run.content = (f"running on {robot}: {h.n_setpoints} set-points at "
                               f"{h.rate_hz:g} Hz from {h.server}")
        threading.Thread(target=self._follow, args=(rx,), name="meshdmp-gui-stream",
                         daemon=True).start()

    def _follow(self, rx: Any) -> None:
        scene = self.viser.scene
        r = 1.3 * self._marker_radius()
        marker = scene.add_icosphere("/live/commanded", radius=r, color=(250, 80, 20),
                                     position=np.asarray(self.state.start if self.state.start
                                                         is not None else (0.0, 0.0, 0.0),
                                                         dtype=float))
        followed = None
        last = 0.0
        try:
            for chunk in rx.chunks(timeout=5.0):
                now = time.monotonic()
                if now - last >= 1.0 / LIVE_RATE_HZ:
                    x, y, z = (float(v) for v in chunk.records["position"][-1])
                    marker.position = (x, y, z)
                    # the followed pose, if the bridge publishes its state (report.bridge)
                    state = getattr(rx.report, "bridge", None)
                    pos = getattr(state, "position", None)
                    if pos is not None:
                        if followed is None:
                            followed = scene.add_icosphere("/live/followed", radius=0.8 * r,
                                                           color=(20, 160, 60),
                                                           position=tuple(pos))
                        fx, fy, fz = (float(v) for v in pos)
                        followed.position = (fx, fy, fz)
                    last = now
            report = rx.report
            self.stream_report = report
            s = report.summary()
            lat = s["send_lateness_ms"]
            state = getattr(report, "bridge", None)
            self.md_run.content = (
                f"stream {s['stream_id']} ended **{s['end']}**"
                f"{' (the server went away)' if s['server_gone'] else ''}: received "
                f"{s['received']} of {s['expected']} set-points, gaps {s['gaps']}, out of "
                f"order {s['out_of_order']}"
                + (f"; send lateness p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} ms, max "
                   f"{lat['max']:.3f} ms" if lat else "")
                + (f"  \nbridge: {state.outcome or state.state} ({state.message}), "
                   f"{state.played} set-points played" if state is not None
                   and hasattr(state, "played") else ""))
        except Exception as exc:
            self.md_run.content = f"**Error:** stream {rx.stream_id}: {exc}"
        finally:
            rx.close()
            self._running_stream = None

    def stop(self) -> None:
        """Stop the robot id's stream."""
        robot = self.tx_robot.value.strip()
        stopped = self.client.stop_stream(robot)
        self.say(f"stopped {', '.join(s['stream_id'] for s in stopped) or 'nothing'}")

    def warmup(self) -> None:
        """Admin: warm the server's geodesic cache at the centre (needs the admin identity)."""
        if self.state.centre is None or self.state.mesh is None:
            raise MeshDMPError("click the centre first")
        try:
            res = self.client.warmup(self.state.mesh, [self.state.centre])
        except NoServerError as exc:
            raise NoServerError(
                "warm-up is an admin key (meshdmp/v1/admin/warmup/...): this page's identity "
                f"is not allowed it, or no server serves it. {exc}") from None
        self.say(f"warmed {sum(r['centres'] for r in res)} centre(s) on {self.state.mesh}")


def main(connect: Sequence[str], *, zenoh_config: str | None = None, host: str = "127.0.0.1",
         port: int = 8080, mesh_files: Mapping[str, str] | None = None,
         robot: str = "robot1", timeout: float = 60.0, units: str = "m") -> int:
    """``meshdmp gui``: serve the page until interrupted."""
    with Client(list(connect), timeout=timeout, config_file=zenoh_config) as client:
        page = OperatorPage(client, host=host, port=port, mesh_files=mesh_files, robot=robot,
                            units=units)
        print(f"meshdmp gui: the operator's page is at {page.url} (service at "
              f"{', '.join(connect)})", flush=True)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            page.close()
    return 0


def _demo_csv_tempfile(content: bytes) -> str:
    fd, path = tempfile.mkstemp(suffix=".csv", prefix="meshdmp-demo-")
    with os.fdopen(fd, "wb") as f:
        f.write(content)
    return path
