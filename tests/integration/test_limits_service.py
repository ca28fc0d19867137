"""Limits in the plan (issue 13): peaks in the reply; a plan over the limits refused naming the
limit and the sample, or time-scaled on request; through the handlers and through a real
service with a real bridge (zenoh on 127.0.0.1, multicast scouting off)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshdmp.errors import LimitExceededError, RequestRefusedError
from meshdmp.limits import MotionLimits, motion_peaks
from meshdmp.rotations import quat_angle_many
from meshdmp.protocol import messages
from meshdmp.server import handlers, workers
from meshdmp.server.config import ServerConfig, mesh_spec

MESH = "panel"


@pytest.fixture(scope="module")
def catalog(tmp_path_factory):
    db = tmp_path_factory.mktemp("skills") / "skills.sqlite"
    return workers.build_catalog(ServerConfig(server_id="lim", meshes=[mesh_spec(MESH)],
                                              skills_db=str(db), worker_nice=0))


@pytest.fixture(scope="module")
def fast_skill(catalog):
    """The old demo's skill: the built-in figure-8 on the panel at the paper's size (0.1 m; the
    service's default is now smaller), 2 s period: 0.48 m/s peak, over the ridges of the panel
    (a fast tool turn)."""
    return handlers.handle_fit(catalog, MESH, messages.FitRequest(
        name="old demo", demo=messages.Demonstration(builtin="figure8", amplitude=0.1)))["skill"]["id"]


def _joined(parts, name):
    return np.concatenate([np.asarray(p[name], float) for p in parts])


def test_plan_over_the_default_limits_is_refused_naming_the_limit_and_the_sample(catalog,
                                                                                 fast_skill):
    req = messages.PlanRequest(skill=fast_skill, duration=2.0)
    with pytest.raises(LimitExceededError) as ei:
        handlers.handle_plan(catalog, MESH, req)
    exc = ei.value
    (v,) = exc.violations  # 0.48 m/s is under 1 m/s: only the tool's turn is too fast
    assert v.limit == "max_angular_speed" and v.bound == 6.0
    assert f"max_angular_speed = 6 rad/s: angular speed {v.peak.value:.4g} rad/s at sample " \
           f"{v.peak.index} (t = {v.peak.t:.4f} s)" in str(exc)
    assert "time_scaling" in str(exc)
    # the sample named is where the plan (planned with room to spare) really turns fastest
    roomy = MotionLimits(max_angular_speed=100.0, max_angle_jump=1.0)
    parts = handlers.handle_plan(catalog, MESH, messages.PlanRequest(skill=fast_skill, duration=2.0,
                                                                limits=roomy))
    q = _joined(parts, "orientations")
    rate = quat_angle_many(q[1:], q[:-1]) / 0.001
    assert int(np.argmax(rate)) + 1 == v.peak.index
    assert rate.max() == pytest.approx(v.peak.value, rel=1e-6)
    assert 0.45 < parts[0]["peaks"]["speed"]["value"] < 0.5
    # on the wire: code "limits" with the details
    reply = messages.error_reply_for("lim", exc)
    err = json.loads(messages.encode(reply))["error"]
    assert err["code"] == "limits"
    assert err["limits"]["violations"][0]["index"] == v.peak.index
    assert err["limits"]["limits"]["max_angular_speed"] == 6.0
    assert err["limits"]["peaks"]["speed"]["value"] == pytest.approx(exc.peaks.speed.value)


def test_a_stream_over_the_limits_is_refused_before_any_setpoint_exists(catalog, fast_skill):
    payload = messages.StreamStartRequest(skill=fast_skill, duration=2.0).encode()
    records, err = _with_catalog(catalog, workers.run_stream_plan, MESH, payload)
    assert records is None
    reply = messages.decode_reply(err)
    assert reply["error"]["code"] == "limits"
    assert "max_angular_speed" in reply["error"]["message"]


def _with_catalog(catalog, fn, *args):
    """Run a worker entry point on this catalog (as the worker process does)."""
    old = workers._CATALOG
    workers._CATALOG = catalog
    try:
        return fn(*args)
    finally:
        workers._CATALOG = old


def test_time_scaling_slows_the_phase_until_the_peaks_fit_and_says_so(catalog, fast_skill):
    # two slowed cycles (the peak of a cut-short plan may lie beyond its end)
    req = messages.PlanRequest(skill=fast_skill, duration=20.0, time_scaling=True)
    parts = handlers.handle_plan(catalog, MESH, req)
    first = parts[0]
    ts = first["time_scaling"]
    assert ts["period_before"] == pytest.approx(2.0)
    before = ts["peaks_before"]["angular_speed"]["value"]
    assert ts["factor"] >= before / 6.0 and ts["period"] == pytest.approx(2.0 * ts["factor"])
    assert "slower" in ts["what"]
    t, P = _joined(parts, "t"), _joined(parts, "positions")
    q, V = _joined(parts, "orientations"), _joined(parts, "velocities")
    assert len(t) == 20001  # the duration is unchanged
    pk = motion_peaks(t, P, q, V)
    lim = MotionLimits()
    assert lim.violations(pk) == []
    assert pk.angular_speed.value == pytest.approx(first["peaks"]["angular_speed"]["value"])
    assert pk.angular_speed.value > 0.9 * 6.0  # slowed just enough, not arbitrarily
    print(f"\nthe panel's figure-8 fits 6 rad/s slowed {ts['factor']:.3f}x: period "
          f"{ts['period']:.2f} s, peak {pk.speed.value:.3f} m/s, tool "
          f"{pk.angular_speed.value:.2f} rad/s (was {before:.2f} rad/s at "
          f"{ts['peaks_before']['speed']['value']:.3f} m/s)")
    assert pk.speed.value == pytest.approx(0.475 / ts["factor"], rel=0.05)
    assert first["limits"] == lim.to_dict()
    rep = first["tool_orientation"]
    assert rep["normals"].startswith("smooth") and rep["turn_limiter"]["max_curvature"] == 100.0
    for p in parts:
        json.dumps(p)


def test_named_limits_are_used_and_the_reply_reports_the_peaks(catalog, fast_skill):
    lim = MotionLimits(max_angular_speed=40.0, max_angle_jump=0.5, max_acceleration=None)
    req = messages.PlanRequest.decode(messages.PlanRequest(skill=fast_skill, duration=1.0,
                                                 limits=lim).encode())
    assert req.limits == lim
    parts = handlers.handle_plan(catalog, MESH, req, part_samples=400)
    assert len(parts) == 3 and all(p["peaks"] == parts[0]["peaks"] for p in parts)
    assert parts[0]["limits"]["max_angular_speed"] == 40.0 and parts[0]["time_scaling"] is None
    # a limit on acceleration refuses the same plan
    with pytest.raises(LimitExceededError, match="max_acceleration = 1 m/s\\^2"):
        handlers.handle_plan(catalog, MESH, messages.PlanRequest(
            skill=fast_skill, duration=1.0, limits=MotionLimits(max_angular_speed=40.0,
                                                                max_angle_jump=0.5,
                                                                max_acceleration=1.0)))


@pytest.mark.parametrize("limits, match", [
    ({"max_sped": 1.0}, r"unknown field `max_sped` - at `\$.limits`; allowed: max_acceleration"),
    ({"max_speed": -1.0}, r"Expected `float` >= 1e-09 - at `\$.limits.max_speed`"),
    ({"max_speed": "fast"}, r"got `str` - at `\$.limits.max_speed`"),
    ([1.0], r"Expected `object \| null`, got `array` - at `\$.limits`"),
])
def test_bad_limits_in_a_request_say_what_is_wrong(limits, match):
    from meshdmp.errors import ProtocolError

    with pytest.raises(ProtocolError, match=match):
        messages.PlanRequest.from_dict({"skill": "sk_1", "limits": limits})


# -- a real service and a real bridge ---------------------------------------------------------------


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    from meshdmp.client.client import Client
    from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
        wait_for_server

    tmp = tmp_path_factory.mktemp("limits-service")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp / "server.log", "w") as log:
        proc = start_server_process(endpoint, tmp / "skills.sqlite", "lim-svc", [MESH], log=log)
    try:
        with Client([endpoint], timeout=60.0) as c:
            wait_for_server(c, "lim-svc", proc)
            sid = c.fit(MESH, name="old demo", amplitude=0.1)["skill"]["id"]
            yield c, sid
    finally:
        assert stop_server_process(proc) == 0, (tmp / "server.log").read_text()


class _Bridge:
    """The robot side: ``run_bridge`` with the bridge's default limits, in a thread."""

    def __init__(self, client, stream_id, **cfg):
        import threading

        from meshdmp import surfaces
        from meshdmp.client.bridge import BridgeConfig, run_bridge
        from meshdmp.client.robot import SimulatedImpedanceRobot

        self.ready, self.report, self.error = threading.Event(), None, None

        def run():
            try:
                self.report = run_bridge(client.session, stream_id, SimulatedImpedanceRobot(),
                                         None, config=BridgeConfig(server_id="lim-svc", **cfg),
                                         mesh=surfaces.builtin(MESH), ready=self.ready)
            except BaseException as exc:
                self.error = exc
                self.ready.set()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        assert self.ready.wait(30.0) and self.error is None, self.error

    def join(self, timeout):
        self.thread.join(timeout)
        if self.error is not None:
            raise self.error
        assert self.report is not None, "the bridge did not finish"
        return self.report


def _bridge(client, stream_id, **cfg):
    return _Bridge(client, stream_id, **cfg)


def test_service_refuses_the_fast_plan_and_the_arm_gets_nothing(service):
    c, sid = service
    with pytest.raises(RequestRefusedError) as ei:
        c.plan(MESH, sid, duration=2.0)
    assert ei.value.code == "limits" and "max_angular_speed = 6 rad/s" in str(ei.value)
    assert ei.value.details["limits"]["violations"][0]["limit"] == "max_angular_speed"
    bridge = _bridge(c, "lim-refused", start_timeout=1.0)
    with c.open_stream("lim-refused") as rx:
        with pytest.raises(RequestRefusedError, match="at sample") as ei:
            c.start_stream(MESH, sid, stream_id="lim-refused", duration=2.0)
        report = bridge.join(timeout=30.0)
        assert rx.report.setpoints == 0 and rx.report.chunks == 0
    assert ei.value.code == "limits"
    assert report.received == 0 and report.commanded == 0 and report.outcome == "no_stream"


def test_service_time_scales_on_request_and_the_default_bridge_accepts_every_setpoint(service):
    c, sid = service
    traj = c.plan(MESH, sid, duration=3.0, time_scaling=True)
    assert traj.report["time_scaling"]["factor"] > 1.5
    assert traj.report["peaks"]["angular_speed"]["value"] <= 6.0
    # default limits; longer buffers and watchdogs than a robot PC's: this 2-core machine is
    # shared and stalls delivery for 100-300 ms under load, which is not what this tests
    bridge = _bridge(c, "lim-scaled", prebuffer=0.3, stall_timeout=1.5, max_lateness=1.5)
    with c.open_stream("lim-scaled") as rx:
        rep = c.start_stream(MESH, sid, stream_id="lim-scaled", duration=3.0, time_scaling=True)
        from meshdmp.protocol import setpoints

        rx.use_header(setpoints.StreamHeader.from_dict(rep["header"]))
        received = rx.run(timeout=10.0)
        report = bridge.join(timeout=30.0)
    assert rep["time_scaling"]["factor"] == pytest.approx(traj.report["time_scaling"]["factor"])
    assert rep["peaks"]["angular_speed"]["value"] <= 6.0
    assert received.complete
    assert report.outcome == "completed", report.message
    assert report.rejected_total == 0 and report.accepted == 3001


def test_a_crease_is_turned_at_the_limited_rate_and_reported_in_the_plan(tmp_path):
    """A 90 deg ridge (z = |x|, 5 mm triangles): the smooth normal field turns by 90 deg over
    the two triangles beside the ridge (up to ~160 rad/m, ~100 along this path); a turn limiter
    of 30 rad/m (``max_tool_curvature``) holds the tool's turn to 30 rad per metre travelled
    there, and the plan says where and how far the tool fell behind."""
    from meshdmp import Mesh, MeshDMP, surfaces
    from meshdmp.server.store import SkillStore

    u = np.linspace(-0.2, 0.2, 81)
    Xg, Yg = np.meshgrid(u, u, indexing="ij")
    V = np.column_stack([Xg.ravel(), Yg.ravel(), np.abs(Xg).ravel()])
    i, j = (a.ravel() for a in np.meshgrid(np.arange(80), np.arange(80), indexing="ij"))
    a, b, c, d = i * 81 + j, (i + 1) * 81 + j, (i + 1) * 81 + j + 1, i * 81 + j + 1
    roof = Mesh(V, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])]),
                name="roof")
    cat = handlers.Catalog(meshes={"roof": handlers.MeshEntry("roof", roof, roof.cache,
                                                              "test")},
                           store=SkillStore(tmp_path / "s.sqlite"), server="roof")
    t, X = surfaces.figure8_demo(roof, centre=[0.0, 0.0, 0.0], period=8.0, amplitude=0.06)
    skill = MeshDMP().fit(roof, t, X)
    rec = cat.store.add(skill.to_dict(), mesh="roof", name="across the ridge", rmse=0.0,
                        period=8.0, n_basis=20)
    lim = MotionLimits(max_angular_speed=30.0, max_angle_jump=0.5)
    parts = handlers.handle_plan(cat, "roof", messages.PlanRequest(skill=rec.id, duration=8.0,
                                                              limits=lim, cutoff_hz=1e4,
                                                              max_tool_curvature=30.0))
    rep = parts[0]["tool_orientation"]["turn_limiter"]
    P, q = _joined(parts, "positions"), _joined(parts, "orientations")
    ds = np.linalg.norm(np.diff(P, axis=0), axis=1)
    turn = quat_angle_many(q[1:], q[:-1])
    print(f"\nroof: limiter held {rep['limited_samples']} samples ({rep['limited_seconds']:.3f} "
          f"s), first at t = {rep['first']['t']:.3f} s, largest lag {rep['max_lag']['deg']:.1f} "
          f"deg; tool turn per metre max {np.max(turn / np.maximum(ds, 1e-12)):.1f} rad/m")
    assert rep["max_curvature"] == 30.0 and rep["limited_samples"] > 50
    assert rep["max_lag"]["deg"] > 5.0 and rep["first"]["index"] >= 0
    assert abs(P[rep["first"]["index"], 0]) < 0.01  # it starts at the ridge (x = 0)
    # with the low-pass off (cut-off 10 kHz) the limiter alone sets the turn: <= 30 rad/m
    moving = ds > 1e-6
    assert (turn[moving] <= 30.0 * ds[moving] * 1.01 + 1e-9).all()
    # and where it held the turn back, the tool's axis was that far behind the normal
    assert parts[0]["tool_orientation"]["max_axis_error"]["deg"] >= rep["max_lag"]["deg"] - 1e-6
