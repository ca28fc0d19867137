"""The operator's page (``meshdmp gui``) in Debian's headless Chromium, driven by Playwright.

Real processes on 127.0.0.1 with multicast scouting off: ``meshdmp serve`` (the ``panel``,
recording its plans), the page (:class:`meshdmp.client.gui.OperatorPage` in this process, or
``meshdmp gui`` as a child process), a real bridge (thread) with the simulated robot, and the
browser. Every check of what the page did goes through the service: the server's plan
recording says around which centre it planned, the bridge's report what it received, the
server's status how a stream ended. The click target is computed here from a camera pose
the test sets through viser (the pixel's ray, intersected with the mesh).

Software WebGL is slow (3-19 FPS): nothing here waits for pixels, only for service-side
effects or page text. Screenshots go to the test's tmp folder; with
``MESHDMP_README_SCREENSHOT=1`` the Preview screenshot also replaces docs/operator-page.png.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.client.client import Client
from meshdmp.picking import first_hit
from meshdmp.protocol.recording import read_recording
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

CHROMIUM = Path("/usr/bin/chromium")
#: DESIGN-NOTES "Browser GUI": software WebGL, no sandbox as root
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
                 "--disable-dev-shm-usage"]
ROOT = Path(__file__).resolve().parents[2]
MESH = "panel"
VIEW = {"width": 1200, "height": 800}
ROBOT = "robot1"
#: the bridge's angular speed limit typed into the page (the test bridge's, below)
MAX_ANGULAR_SPEED = 40.0
LOOPBACK = {"127.0.0.1", "localhost"}


def _browser(pw, tmp: Path):
    """Debian's chromium, at the lowest CPU priority: software WebGL takes whatever CPU it
    gets, and the bridge's 1 kHz loop and the streamer must not wait for it."""
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: the GUI test drives Debian's chromium. Install it "
                    "with `make setup` (as root it runs apt-get install -y chromium) or "
                    "`apt-get install chromium`")
    wrapper = tmp / "chromium-niced"
    wrapper.write_text(f'#!/bin/sh\nexec nice -n 19 {CHROMIUM} "$@"\n')
    wrapper.chmod(0o755)
    return pw.chromium.launch(executable_path=str(wrapper), args=CHROMIUM_ARGS)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = _browser(pw, tmp_path_factory.mktemp("chromium"))
        try:
            yield b
        finally:
            b.close()


class Tab:
    """A browser page that records every request it makes."""

    def __init__(self, browser, url: str, shots: Path, viewport: dict | None = None) -> None:
        self.requests: list[str] = []
        self.page = browser.new_page(viewport=viewport or VIEW)
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("websocket", lambda ws: self.requests.append(ws.url))
        self.shots = shots
        self.page.goto(url)

    def text(self, text: str, timeout: float = 30.0) -> None:
        self.page.get_by_text(text).first.wait_for(timeout=timeout * 1000)

    def button(self, name: str) -> None:
        self.page.get_by_role("button", name=name, exact=True).click()

    def fill(self, label: str, value: float, handle, timeout: float = 20.0) -> None:
        """Type ``value`` into the number field ``label``; wait until the page has it (the
        page's ``handle``), typing again if a concurrent update overwrote it."""
        box = self.page.get_by_label(label, exact=True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            box.fill(f"{value:g}")
            box.press("Tab")  # commit the value (blur), not arrow keys: they move the camera
            try:
                _wait(lambda: handle.value == value, 5, label)
                return
            except AssertionError:
                continue
        raise AssertionError(f"the page did not take {label} = {value:g} (it has "
                             f"{handle.value!r})")

    def shot(self, name: str) -> Path:
        path = self.shots / f"{name}.png"
        self.page.screenshot(path=str(path))
        return path

    def hosts(self) -> set[str]:
        """Hosts of every request (``data:`` URLs hold no request; ``blob:`` ones name the
        page that made them)."""
        urls = [u[len("blob:"):] if u.startswith("blob:") else u for u in self.requests]
        return {urlparse(u).hostname or u for u in urls if not u.startswith("data:")}

    def dismiss_notices(self) -> None:
        """Close the browser-side notices (e.g. "software WebGL") so pictures show the part."""
        for button in self.page.locator("[class*='Notification'] button").all():
            try:
                button.click(timeout=2000)
            except Exception:
                pass

    def close(self) -> None:
        self.page.close()


T0 = [time.monotonic()]


def _lap(what: str) -> None:
    if os.environ.get("MESHDMP_GUI_TIMING"):
        print(f"{time.monotonic() - T0[0]:7.2f} s  {what}", flush=True)


def _wait(cond, timeout: float, what: str, poll: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


# -- the camera: a pose set through viser, the ray of a pixel computed here ---------------------

def _basis(position, look_at, up):
    f = np.asarray(look_at, float) - np.asarray(position, float)
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    return f, r, np.cross(r, f)


def pixel_ray(cam: dict, px: float, py: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray (origin, unit direction) through canvas pixel (px, py) of a perspective camera
    with vertical field of view ``fov`` looking from ``position`` at ``look_at``."""
    f, r, u = _basis(cam["position"], cam["look_at"], cam["up"])
    t = np.tan(cam["fov"] / 2)
    x = (2 * px / cam["width"] - 1) * t * cam["width"] / cam["height"]
    y = (1 - 2 * py / cam["height"]) * t
    d = f + x * r + y * u
    return np.asarray(cam["position"], float), d / np.linalg.norm(d)


def world_to_pixel(cam: dict, p) -> tuple[float, float]:
    f, r, u = _basis(cam["position"], cam["look_at"], cam["up"])
    v = np.asarray(p, float) - cam["position"]
    t = np.tan(cam["fov"] / 2)
    x = (v @ r) / (v @ f) / (t * cam["width"] / cam["height"])
    y = (v @ u) / (v @ f) / t
    return (x + 1) / 2 * cam["width"], (1 - y) / 2 * cam["height"]


def set_camera(page, position, look_at, timeout: float = 20.0) -> dict:
    """Set the (only) browser's camera through viser; wait until the browser reports it."""
    (client,) = page.viser.get_clients().values()
    seen: list = []
    client.camera.on_update(lambda cam: seen.append((np.array(cam.position),
                                                     np.array(cam.look_at))))
    client.camera.up_direction = (0.0, 0.0, 1.0)
    client.camera.position = tuple(position)  # moves look_at along: set it after
    client.camera.look_at = tuple(look_at)
    _wait(lambda: any(np.allclose(p, position, atol=1e-6) and np.allclose(a, look_at, atol=1e-6)
                      for p, a in seen), timeout,
          "the browser to report the camera pose the test set")
    cam = client.camera
    assert np.allclose(cam.look_at, look_at, atol=1e-6), cam.look_at
    return {"position": np.array(position, float), "look_at": np.array(look_at, float),
            "up": np.array([0.0, 0.0, 1.0]), "fov": float(cam.fov),
            "width": float(cam.image_width), "height": float(cam.image_height)}


def click_on_part(tab, cam: dict, mesh, c, offset) -> np.ndarray:
    """Click the pixel over the first surface point near ``c + offset`` (x, y) that the camera
    sees (not hidden behind the relief); return the surface point under that pixel, computed
    here from the camera (its ray intersected with the mesh)."""
    for k in range(20):
        target = mesh.project(c + [offset[0] + 0.004 * k, offset[1], 0]).position
        px, py = (round(v) for v in world_to_pixel(cam, target))
        hit = first_hit(mesh, *pixel_ray(cam, px, py))
        if hit is not None and np.linalg.norm(hit.position - target) < 0.005:
            break
    else:
        raise AssertionError(f"no visible surface point near {offset}")
    assert 0 < px < 800 and 0 < py < VIEW["height"], (px, py)  # left of the page's panel
    tab.page.mouse.click(px, py)
    time.sleep(0.5)
    return hit.position


# -- processes ----------------------------------------------------------------------------------

class Service:
    """``meshdmp serve`` on a fixed endpoint (restartable), recording its plans."""

    def __init__(self, tmp: Path, server_id: str, extra: list[str] | None = None) -> None:
        self.tmp, self.id, self.extra = tmp, server_id, extra or []
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.rec = tmp / "rec"
        self.proc = None

    def start(self, client: Client | None = None) -> None:
        self.log = open(self.tmp / f"server-{time.time_ns()}.log", "w")
        self.proc = start_server_process(self.endpoint, self.tmp / "skills.sqlite", self.id,
                                         [MESH], extra=["--record-dir", str(self.rec)]
                                         + self.extra, log=self.log)
        if client is not None:
            wait_for_server(client, self.id, self.proc, timeout=90)

    def stop(self) -> None:
        if self.proc is not None:
            code = stop_server_process(self.proc)
            self.log.close()
            self.proc = None
            assert code == 0, "the server did not stop cleanly"

    def plans(self) -> list[Path]:
        return sorted(self.rec.glob("plan-*.mcap"), key=lambda p: p.stat().st_mtime)


#: a robot-side bridge process: ``run_bridge`` with the simulated robot, report as JSON
BRIDGE = """
import json, sys
from meshdmp import surfaces
from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.protocol.zconfig import client_config
endpoint, robot, mesh, cfg = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
def ready():
    print("ready", flush=True)
# client mode, as a bridge joins a deployment: its state publications are then forwarded to
# the page's session (a peer does not forward one peer's publications to another)
report = run_bridge(client_config([endpoint], mode="client"), robot,
                    config=BridgeConfig(**cfg), mesh=surfaces.builtin(mesh), ready=ready)
print(json.dumps(report.to_dict(), default=str), flush=True)
"""
#: the bridge's limits and buffers in this test: the panel's relief turns the tool at up to
#: ~30 rad/s (as in the demo); the machine is a loaded 2-core VM where delivery stalls of
#: 100-300 ms happen and the bridge's own loop is starved as long (load average 8 on 2 cores
#: while this was written), so the jitter buffer, the stall and the overrun watchdogs are
#: longer than the defaults (0.02 s, 0.25 s, 0.2 s), which suit a robot PC. This test is about
#: the page; the bridge's timing is tested in test_bridge_*.py and bench_bridge.py
BRIDGE_CONFIG = {"max_angular_speed": MAX_ANGULAR_SPEED, "prebuffer": 0.5, "stall_timeout": 1.5,
                 "max_lateness": 1.5, "start_timeout": 40.0}


class BridgeProcess:
    """A real bridge in its own process, as on a robot PC (a thread here would share the
    GIL with the page and the browser driver), with the simulated robot."""

    def __init__(self, endpoint: str, tmp: Path) -> None:
        self.out = tmp / f"bridge-{time.time_ns()}.json"
        self.err = open(self.out.with_suffix(".log"), "w")
        self.stdout = open(self.out, "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", BRIDGE, endpoint, ROBOT, MESH, json.dumps(BRIDGE_CONFIG)],
            stdout=self.stdout, stderr=self.err, start_new_session=True, cwd=ROOT)
        _wait(lambda: "ready" in self.out.read_text() or self.proc.poll() is not None, 30,
              "the bridge to subscribe")
        assert self.proc.poll() is None, self.out.with_suffix(".log").read_text()

    def join(self, timeout: float) -> dict:
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)
            raise AssertionError("the bridge did not finish") from None
        finally:
            self.stdout.close()
            self.err.close()
        return json.loads(self.out.read_text().splitlines()[-1])


def _plan_centre(path: Path) -> np.ndarray:
    rec = read_recording(path)
    meta = dict(rec.metadata)["meshdmp"]
    return np.array(json.loads(meta["centre"]))


def _centre_line(path: Path) -> np.ndarray:
    """The centre path (m, (k, 3)) of a moving-centre plan, from the server's recording."""
    rec = read_recording(path)
    for _, m in rec.decoded("/plan"):
        for ent in m["entities"]:
            if ent["id"].endswith("/centre"):
                return np.array([[p["x"], p["y"], p["z"]] for p in ent["lines"][0]["points"]])
    raise AssertionError(f"{path.name} has no centre path")


def _finished(client: Client, stream_id: str) -> list[dict]:
    return [f for s in client.status() for f in s["finished"] if f["stream_id"] == stream_id]


# -- the tests ----------------------------------------------------------------------------------

def test_click_centre_and_start_preview_run_and_stop(tmp_path, browser):
    from meshdmp.client.gui import OperatorPage

    T0[0] = time.monotonic()
    svc = Service(tmp_path, "gui-srv")
    mesh = surfaces.builtin(MESH)
    with Client([svc.endpoint], timeout=60.0) as client:
        svc.start(client)
        page = OperatorPage(client, port=free_port())
        _lap("server up + page")
        tab = None
        try:
            assert page.viser.get_host() == "127.0.0.1"
            tab = Tab(browser, page.url, tmp_path)
            tab.text("Service: up")
            tab.text(f"mesh {MESH}:")
            _lap("page loaded")
            # fit a skill from the page (the built-in figure-8, 1 s); the service stores it
            tab.fill("Pattern period (s)", 1.0, page.num_fit_period)
            tab.button("Fit the built-in figure-8")
            tab.text("fitted skill", timeout=60)
            (skill,) = [s for s in client.skills() if s["name"] == "figure-8"]
            assert skill["period"] == pytest.approx(1.0)
            _lap("fitted")

            # a known camera, then click the centre and the start where the test computes them
            c = (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0)) / 2
            cam = set_camera(page, c + np.array([0.04, -0.36, 0.38]), c)
            hits = []
            for offset in ([-0.04, 0.01], [0.01, 0.02]):  # centre, then start (5 cm away)
                hits.append(click_on_part(tab, cam, mesh, c, offset))
            tab.text("start distance")
            _lap("clicked")
            tab.fill("Duration (s)", 3.0, page.num_duration)
            tab.fill("Cycle period (s, 0: the skill's)", 1.5, page.num_period)  # skill's: 1 s
            # the bridge's default angular limit (6 rad/s) is too low for the panel's relief:
            # the service refuses, the page shows why and draws the refused path
            tab.button("Preview")
            try:
                tab.text("Refused (limits)", timeout=60)
            except Exception:
                raise AssertionError(f"{page.md_preview.content!r} {page.md_message.content!r}")
            assert "max_angular_speed = 6 rad/s" in tab.page.content()
            tab.shot("refused")
            tab.fill("Bridge max angular speed (rad/s)", MAX_ANGULAR_SPEED, page.num_max_ang)

            before = set(svc.plans())
            tab.button("Preview")
            tab.text("Plan OK", timeout=60)
            new = _wait(lambda: [p for p in svc.plans() if p not in before], 30,
                        "the server's recording of the plan")
            (plan_file,) = new
            centre = _plan_centre(plan_file)
            edge = mesh.mean_edge_length
            # the server planned around the surface point under the first click ...
            assert np.linalg.norm(centre - hits[0]) < edge, (centre, hits[0], edge)
            # ... and started from the one under the second
            _, P, _ = read_recording(plan_file).poses("/setpoints")
            assert np.linalg.norm(P[0] - hits[1]) < edge, (P[0], hits[1])
            assert len(P) == 3001
            _lap("previewed")
            # with the page's 1.5 s period the motion is back at its start after 1.5 s
            away = np.linalg.norm(P[:1500] - P[0], axis=1).max()
            assert np.linalg.norm(P[1500] - P[0]) < 0.05 * away, (P[1500], P[0], away)
            tab.dismiss_notices()
            time.sleep(4)  # software WebGL: let the path render before the picture
            preview = tab.shot("preview")
            if os.environ.get("MESHDMP_README_SCREENSHOT") == "1":
                (ROOT / "docs").mkdir(exist_ok=True)
                shutil.copy(preview, ROOT / "docs" / "operator-page.png")
                _lap("screenshot")

            # a moving centre: a third click sets where it goes, at the page's speed
            tab.page.get_by_label("Moving centre", exact=True).check()
            tab.fill("Centre speed (m/s)", 0.02, page.num_centre_speed)
            tab.button("centre end")
            _wait(lambda: page.bg_next.value == "centre end", 20, "the page to take the choice")
            hits.append(click_on_part(tab, cam, mesh, c, [-0.04, -0.03]))
            tab.text("centre end:")
            before = set(svc.plans())
            tab.button("Preview")
            tab.text("Plan OK", timeout=60)
            (plan_file,) = _wait(lambda: [p for p in svc.plans() if p not in before], 30,
                                 "the server's recording of the moving-centre plan")
            line = _centre_line(plan_file)  # the server's centre path: first click to third
            assert np.linalg.norm(line[0] - hits[0]) < edge, (line[0], hits[0])
            assert np.linalg.norm(line[-1] - hits[2]) < edge, (line[-1], hits[2])
            _lap("moving previewed")
            # a second browser on the same page sees the same choices
            other = Tab(browser, page.url, tmp_path, viewport={"width": 640, "height": 480})
            try:
                other.text("centre end:")
                other.text("Plan OK")
                assert other.hosts() <= LOOPBACK, other.hosts()
            finally:
                other.close()

            _lap("second browser")
            # Run: the bridge receives the whole stream
            bridge = BridgeProcess(svc.endpoint, tmp_path)
            _lap("bridge started")
            tab.button("Run")
            tab.text("running on " + ROBOT)
            time.sleep(1.5)
            tab.shot("running")
            report = bridge.join(40)
            assert report["outcome"] == "completed", (report["outcome"], report["message"])
            assert report["received"] == 3001 and report["accepted"] == 3001
            assert report["missing"] == 0
            tab.text("ended completed", timeout=20)
            # the bridge publishes its state: the page shows its followed pose and outcome
            _wait(lambda: "bridge: completed" in tab.page.content(), 20,
                  "the bridge's own report in the page")
            _lap("run done")
            (done,) = _finished(client, ROBOT)
            assert done["reason"] == "completed" and done["last_seq"] == 3000

            # a second, longer run, stopped from the page
            tab.fill("Duration (s)", 20.0, page.num_duration)
            bridge = BridgeProcess(svc.endpoint, tmp_path)
            tab.button("Run")
            tab.text("running on " + ROBOT)
            _wait(lambda: any(s["streams"] for s in client.status()), 20,
                  "the server to run the stream")
            time.sleep(1.0)
            tab.button("Stop")
            report = bridge.join(40)
            # the bridge stops on the end message, or on its buffer running dry if the end
            # message is late (a loaded machine); either way smoothly, before the end
            assert report["outcome"] in ("server_stopped", "underrun"), (report["outcome"],
                                                                          report["message"])
            assert 0 < report["received"] < 20001 and report["rejected"] == {}
            ends = _wait(lambda: [f for f in _finished(client, ROBOT) if f["reason"] == "stopped"],
                         20, "the stream to end stopped")
            assert ends[0]["last_seq"] < 20000
            tab.text("ended stopped", timeout=20)
            _lap("stop done")
            tab.shot("stopped")
            assert tab.hosts() <= LOOPBACK, tab.hosts()
        finally:
            if tab is not None:
                tab.close()
            page.close()
            svc.stop()


def test_a_page_left_open_survives_a_server_restart(tmp_path, browser):
    from meshdmp.client.gui import OperatorPage

    svc = Service(tmp_path, "gui-restart")
    with Client([svc.endpoint], timeout=30.0) as client:
        svc.start(client)
        client.fit(MESH, name="before", period=10.0)  # 0.1 m/s: within the default limits
        page = OperatorPage(client, port=free_port(), health_period=0.5)
        tab = None
        try:
            tab = Tab(browser, page.url, tmp_path)
            tab.text(f"mesh {MESH}:")
            svc.stop()
            tab.text("Service: gone", timeout=20)
            tab.button("Preview")  # the page answers, with the service's error
            tab.text("no MeshDMP server is reachable", timeout=20)
            tab.shot("gone")
            svc.start(client)
            tab.text("and is back", timeout=60)
            tab.text("was gone for")
            tab.shot("back")
            before = set(svc.plans())
            tab.button("Preview")
            tab.text("samples over", timeout=60)
            _wait(lambda: [p for p in svc.plans() if p not in before], 30,
                  "a plan recorded by the restarted server")
            assert tab.hosts() <= LOOPBACK, tab.hosts()
        finally:
            if tab is not None:
                tab.close()
            page.close()
            svc.stop()


def test_the_page_with_operator_credentials_cannot_warm_up(tmp_path, browser):
    """``meshdmp gui --zenoh-config operator.json5`` against a server enforcing the ACL."""
    from meshdmp.server import acl

    dep = tmp_path / "zenoh"
    acl.write_deployment(dep, acl.default_identities(bridges=[ROBOT], example=True),
                         example=True)
    svc = Service(tmp_path, "gui-acl",
                  extra=["--zenoh-config", str(dep / "server-standalone.json5")])
    port = free_port()
    with Client([svc.endpoint], timeout=30.0,
                config_file=str(dep / "admin.json5")) as admin:
        svc.start(admin)
        admin.fit(MESH, name="acl")
        log = open(tmp_path / "gui.log", "w")
        gui = subprocess.Popen([sys.executable, "-m", "meshdmp.apps.cli", "gui", "--connect",
                                svc.endpoint, "--zenoh-config", str(dep / "operator.json5"),
                                "--port", str(port)], stdout=log, stderr=log,
                               start_new_session=True, cwd=ROOT)
        tab = None
        try:
            url = f"http://127.0.0.1:{port}/"
            _wait(lambda: f"page is at {url}" in (tmp_path / "gui.log").read_text()
                  or gui.poll() is not None, 60, "meshdmp gui to start")
            assert gui.poll() is None, (tmp_path / "gui.log").read_text()
            tab = Tab(browser, url, tmp_path)
            tab.text(f"mesh {MESH}:", timeout=40)  # the operator may list and load meshes
            _wait(lambda: "acl (panel)" in tab.page.content(), 20, "the skills list")  # and skills
            # the operator may fit: a demonstration CSV uploaded in the page
            t, X = surfaces.figure8_demo(surfaces.builtin(MESH), period=1.0, dt=0.005)
            csv = tmp_path / "wipe_demo.csv"
            np.savetxt(csv, np.c_[t, X], delimiter=",", header="t,x,y,z", comments="")
            tab.page.get_by_label("Forcing frame (fit)", exact=True).click()
            tab.page.get_by_role("option", name="velocity").click()
            time.sleep(1.0)  # the choice reaches the page process
            tab.page.set_input_files("input[type=file]", str(csv))
            tab.text("fitted skill", timeout=60)
            (fitted,) = [s for s in admin.skills() if s["name"] == "wipe_demo"]
            assert fitted["period"] == pytest.approx(1.0, abs=0.01)
            assert admin.skill(fitted["id"])["params"]["frame"] == "velocity"  # as chosen
            tab.page.get_by_text("Admin", exact=True).click()
            tab.button("Warm up the cache at the centre")
            tab.text("click the centre first")
            tab.page.mouse.click(580, 470)  # the part fills the middle of the default view
            _wait(lambda: "centre:" in tab.page.content(), 20, "the centre marker text")
            tab.button("Warm up the cache at the centre")
            tab.text("this page's identity is not allowed it", timeout=30)
            assert "access control refuses this session" in tab.page.content()
            tab.shot("warmup-refused")
            assert tab.hosts() <= LOOPBACK, tab.hosts()
        finally:
            if tab is not None:
                tab.close()
            gui.send_signal(signal.SIGINT)
            try:
                gui.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(gui.pid, signal.SIGKILL)
                gui.wait(5)
            log.close()
            svc.stop()
