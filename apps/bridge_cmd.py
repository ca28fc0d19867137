"""``meshdmp bridge``: follow a set-point stream with a simulated robot (the iiwa14 or a free mass)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path


def register(subparsers) -> None:
    """Add the ``bridge`` sub-command."""
    p = subparsers.add_parser(
        "bridge",
        description="Subscribe to meshdmp/v1/stream/STREAM_ID/*, play the set-points out at "
                    "1 kHz to a simulated robot under Cartesian impedance (K = blkdiag(2500, "
                    "2500, 1200, 180, 180, 180)): the KUKA LBR iiwa 14 in pybullet pressing on "
                    "the workpiece (--robot iiwa14, needs --mesh) or a free 6-DoF mass "
                    "(--robot point-mass); reject unsafe set-points, stop smoothly when the "
                    "stream ends, stalls, its server disappears or the arm reaches a joint "
                    "limit. Start the bridge BEFORE starting the stream.")
    p.add_argument("stream_id", help="the stream to follow")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint of the server (default tcp/127.0.0.1:7447); repeatable")
    p.add_argument("--zenoh-config", metavar="FILE", help="zenoh JSON5 config (TLS, ACL, ...)")
    p.add_argument("--insecure", action="store_true",
                   help="connect off loopback without TLS (tcp/: the set-points travel "
                   "unencrypted and unauthenticated, and can be altered in flight)")
    p.add_argument("--server-id", help="liveliness token to watch (default: the stream header's)")
    p.add_argument("--mesh", metavar="[NAME=]FILE",
                   help="built-in surface name or mesh file (NAME: its name in the cell, "
                        "default the file's stem): enables the off-surface check (and is the "
                        "iiwa14's workpiece)")
    p.add_argument("--units", choices=("m", "cm", "mm", "in"),
                   help="length unit of the --mesh file (default m); everything inside is SI")
    p.add_argument("--repair", action="store_true",
                   help="repair the --mesh file as the server's --repair does")
    p.add_argument("--cell", metavar="CELL.toml",
                   help="this robot's cell file (docs/robot.md, 'Robot cells'): the part's pose "
                        "(its [parts.NAME] for the --mesh), the tool; the bridge checks the "
                        "set-points it has buffered against it before the arm moves (reach as "
                        "one joint path, joint limits and speeds, links clear of the part) and "
                        "refuses the stream, never moving, if they fail")
    p.add_argument("--robot", choices=("iiwa14", "point-mass", "ros2"),
                   help="backend: a simulated one (default: iiwa14 with a --cell for the iiwa14, "
                        "else point-mass), or a real arm behind a ROS 2 Cartesian controller "
                        "(ros2: --target-topic, --feedback-topic)")
    p.add_argument("--part-pose", metavar="X,Y,Z[,ROLL,PITCH,YAW]",
                   help="iiwa14: the mesh frame in the robot's base frame (m, degrees; default: the "
                        "part's centre 0.6 m in front of the robot, its top 0.3 m up, its x axis along the robot's y)")
    p.add_argument("--record", metavar="FILE.mcap", help="record commanded/followed poses (MCAP)")
    p.add_argument("--plot", metavar="OUT.png",
                   help="write commanded vs followed pose (needs --record; also OUT-3d.png)")
    p.add_argument("--max-speed", type=float, help="m/s (default 1.0)")
    p.add_argument("--max-angular-speed", type=float, help="rad/s of the tool orientation (default 6.0)")
    p.add_argument("--max-jump", type=float, help="m between consecutive set-points (default 0.005)")
    p.add_argument("--surface-tolerance", type=float, help="m from the mesh (default 0.002)")
    p.add_argument("--stop-time", type=float, help="minimum stop ramp, s (default 0.1)")
    p.add_argument("--max-decel", type=float, help="m/s^2 (default 2.0)")
    p.add_argument("--prebuffer", type=float,
                   help="s of jitter buffer, or the stream's lead when longer (default 0.02)")
    p.add_argument("--max-lateness", type=float,
                   help="s the 1 kHz loop may fall behind before it faults (default 0.2; 30 with "
                        "--robot iiwa14, whose physics runs inside the tick)")
    p.add_argument("--start-timeout", type=float, help="s (default 10)")
    p.add_argument("--realtime-priority", type=int,
                   help="ask SCHED_FIFO at this priority for the 1 kHz loop (default 0: don't); "
                        "the report says whether it was granted")
    p.add_argument("--timeout", type=float, help="stop (smoothly) after this many seconds")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    _add_ros2_arguments(p)
    p.set_defaults(func=_main)


def _add_ros2_arguments(p: argparse.ArgumentParser) -> None:
    """The ROS 2 options (apps/bridge_ros2.py acts on them)."""
    g = p.add_argument_group(
        "ROS 2 (rmw_zenoh)",
        "Publish on, or drive a robot through, a ROS 2 graph that uses rmw_zenoh (ROS 2 Jazzy "
        "or later, or Humble with rmw_zenoh): standard geometry_msgs/diagnostic_msgs types, "
        "nothing to build on the robot PC.")
    g.add_argument("--ros2", action="store_true",
                   help="also publish the commanded pose (geometry_msgs/msg/PoseStamped on "
                        "PREFIX/STREAM_ID/target_pose, every tick), twist (TwistStamped on "
                        ".../target_twist) and the bridge's state (diagnostic_msgs/msg/"
                        "DiagnosticStatus on .../state)")
    g.add_argument("--ros2-router", metavar="ENDPOINT",
                   help="the ROS 2 graph's zenoh router, rmw_zenohd (default tcp/127.0.0.1:7447)")
    g.add_argument("--ros2-domain", type=int, metavar="ID",
                   help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)")
    g.add_argument("--ros2-distro", choices=("jazzy", "humble"), default="jazzy",
                   help="key and token form: jazzy (RIHS01 type hashes; also Kilted, Rolling) or "
                        "humble (default jazzy)")
    g.add_argument("--ros2-prefix", default="/meshdmp", metavar="NS",
                   help="topic prefix of --ros2's topics (default /meshdmp)")
    g.add_argument("--ros2-frame", metavar="FRAME",
                   help="header.frame_id: the robot's base link (default: the --cell's "
                        "base_link, else lbr_iiwa_link_0 with --robot iiwa14, else base_link); "
                        "poses are mapped into it by the part's pose (--cell or --part-pose)")
    g.add_argument("--target-topic", metavar="TOPIC",
                   help="--robot ros2: the controller's PoseStamped target, e.g. "
                        "/cartesian_motion_controller/target_frame")
    g.add_argument("--feedback-topic", metavar="TOPIC",
                   help="--robot ros2: the PoseStamped the arm's current pose is read from, e.g. "
                        "/cartesian_motion_controller/current_pose")
    g.add_argument("--feedback-timeout", type=float, default=1.0, metavar="S",
                   help="--robot ros2: silence on the feedback topic that stops the stream "
                        "(default 1 s)")


def _load_mesh(spec: str, units: str | None = None, repair: bool = False):
    """``[NAME=]FILE`` or a built-in surface -> (name, Mesh); ``units`` for a file only."""
    from meshdmp import load_mesh, surfaces
    from meshdmp.errors import ConfigError
    from meshdmp.io import extent_warning, mesh_extent

    name, _, path = spec.rpartition("=")
    if not name:
        name, path = "", spec
    if path in surfaces.BUILTIN:
        if units not in (None, "m"):
            raise ConfigError(f"--units {units} applies to a mesh file, not the built-in {path!r}")
        return name or path, surfaces.builtin(path)
    mesh = load_mesh(path, units=units or "m", repair=repair)
    warn = extent_warning(mesh_extent(mesh.vertices), units or "m", f"--mesh {path}")
    if warn:
        print(f"warning: {warn}", flush=True)
    return name or Path(path).stem, mesh


def parse_part_pose(text: str):
    """``"x,y,z[,roll,pitch,yaw]"`` (m, degrees; extrinsic x-y-z) -> :class:`~meshdmp.client.robot.Pose`."""
    from scipy.spatial.transform import Rotation

    from meshdmp.client.robot import Pose

    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) not in (3, 6):
        raise ValueError(f"--part-pose wants X,Y,Z or X,Y,Z,ROLL,PITCH,YAW, got {text!r}")
    rpy = v[3:] if len(v) == 6 else [0.0, 0.0, 0.0]
    return Pose.of(v[:3], Rotation.from_euler("xyz", rpy, degrees=True).as_quat())


def cell_tool(cell):
    """The simulated iiwa14's tool for a cell's ``[tool]``: its TCP ``length`` from the flange
    (a 10 mm tip sphere ending there)."""
    from meshdmp.client.robot import Tool

    tip = min(0.01, cell.tool.length / 2)
    return Tool(length=cell.tool.length - tip, tip_radius=tip)


def make_robot(kind: str, mesh=None, part_pose=None, tool=None):
    """The simulated backend ``kind`` (``"iiwa14"`` or ``"point-mass"``)."""
    if kind == "iiwa14":
        from meshdmp.client.robot import Iiwa14Robot

        # a part meeting the arm's parked pose is refused at stream start, once the plan's
        # start (where the simulated arm then waits) is known
        return Iiwa14Robot(mesh, part_pose=part_pose, defer_start_check=True,
                           **({} if tool is None else {"tool": tool}))
    if kind == "point-mass":
        from meshdmp.client.robot import SimulatedImpedanceRobot

        return SimulatedImpedanceRobot()
    raise ValueError(f"unknown robot {kind!r}: iiwa14 or point-mass")


def _main(args: argparse.Namespace) -> int:
    from meshdmp.errors import MeshDMPError
    from meshdmp.protocol import keys
    from meshdmp.protocol.recording import Recorder

    from meshdmp.client.bridge import BridgeConfig, run_bridge
    from meshdmp.protocol.zconfig import DEFAULT_ENDPOINT, check_link_security, make_config

    given = {k: getattr(args, k) for k in ("max_speed", "max_angular_speed", "max_jump", "surface_tolerance",
                                            "stop_time", "max_decel", "prebuffer",
                                            "start_timeout", "server_id", "max_lateness",
                                            "realtime_priority")}
    cell = check = tool = None
    if args.cell:
        from meshdmp.cell import load_cell

        cell = load_cell(args.cell)
    if args.robot is None:
        args.robot = "iiwa14" if cell is not None and cell.robot.model == "iiwa14" else "point-mass"
    if args.robot == "iiwa14" and given["max_lateness"] is None:
        given["max_lateness"] = 30.0
    cfg = BridgeConfig(**{k: v for k, v in given.items() if v is not None})
    if args.units and not args.mesh:
        raise MeshDMPError("--units is the unit of the --mesh file: give --mesh too")
    name, mesh = _load_mesh(args.mesh, args.units, args.repair) if args.mesh else (None, None)
    if args.robot == "iiwa14" and mesh is None:
        raise MeshDMPError("--robot iiwa14 needs --mesh (the workpiece it presses on)")
    part_pose = parse_part_pose(args.part_pose) if args.part_pose else None
    if cell is not None:
        from meshdmp.client.bridge.cell_check import CellCheck, cell_part_name
        from meshdmp.client.robot import Pose

        if mesh is None:
            raise MeshDMPError("--cell checks the plan against the part: give --mesh too")
        if part_pose is not None:
            raise MeshDMPError("--part-pose and --cell both place the part: the cell's "
                               "[parts.NAME] pose is the one; drop --part-pose")
        part = cell_part_name(cell, name)
        check = CellCheck(cell, part, mesh, args.stream_id)
        placed = cell.part(part)
        part_pose = Pose.of(placed.position, placed.orientation)
        if cell.robot.model == "iiwa14":
            tool = cell_tool(cell)
        print(f"bridge: cell {args.cell}: part {part!r} at {placed.pose} (m, rad); the buffered "
              "set-points are checked against it before the arm moves", flush=True)
    ros = None
    if args.ros2 or args.robot == "ros2":
        from .bridge_ros2 import Ros2Link

        ros = Ros2Link(args, part_pose,
                       base_link=cell.robot.base_link if cell is not None else None)
    try:
        robot = ros.make_robot(args.stream_id) if ros is not None and args.robot == "ros2" \
            else make_robot(args.robot, mesh, part_pose, tool)
        output = ros.make_output(args.stream_id) if ros is not None and args.ros2 else None
    except BaseException:
        if ros is not None:
            ros.close()
        raise
    # a zenoh client of its server (or router): that node forwards the bridge's state
    # (meshdmp/v1/stream/ID/bridge) to the operator's session too
    conf = make_config(mode="client", connect=args.connect or [DEFAULT_ENDPOINT], listen=[],
                       config_file=args.zenoh_config)
    notice = check_link_security(conf, "bridge", args.insecure)
    if notice:
        print(notice, file=sys.stderr, flush=True)
    recorder = None
    if args.record:
        recorder = Recorder(args.record, mesh=mesh,
                            metadata={"stream_id": args.stream_id, "role": "bridge"})
        for s in recorder.salvaged:
            print(f"salvaged a leftover recording: {s.part} -> {s.output} ({s.messages} messages)")
    from meshdmp.client.warm import warm_bridge_kernels

    print(f"bridge: the 1 kHz loop's kernels loaded (numba cache) in {warm_bridge_kernels():.1f} s, "
          "before it starts", flush=True)
    print(f"bridge: waiting for stream {args.stream_id!r} (state on "
          f"{keys.bridge_state_key(args.stream_id)}) ...", flush=True)
    t0 = time.monotonic()
    try:
        report = run_bridge(conf, args.stream_id, robot, recorder, config=cfg, mesh=mesh,
                            timeout=args.timeout, checks=[check] if check is not None else [],
                            ros2=output)
    finally:
        path = recorder.close() if recorder is not None else None
        if ros is not None:
            ros.close()  # the ROS 2 session, and the ROS 2 robot if it is one
        if ros is None or robot is not ros.robot:
            robot.close()
    if args.json:
        print(json.dumps(report.to_dict(), indent=2, default=str))
    else:
        tr = report.tracking or {}
        print(f"bridge: {report.outcome} ({report.message}) after {time.monotonic() - t0:.2f} s")
        if check is not None and check.report is not None:
            print(f"  cell pre-flight of the buffered set-points: {check.summary()}")
        print(f"  set-points: {report.received} received, {report.accepted} accepted, "
              f"{report.rejected_total} rejected {report.rejected or ''}, "
              f"{report.duplicates} duplicates, {report.missing} missing in {report.gaps} gaps")
        print(f"  loop: {report.ticks} ticks, p99 lateness {report.p99_lateness * 1e3:.3f} ms, "
              f"max {report.max_lateness * 1e3:.3f} ms; max step {report.max_step * 1e3:.3f} mm; "
              f"at {report.realtime}; dwell: {report.dwell()}")
        if report.stop_duration is not None:
            print(f"  stop: {report.stop_duration:.3f} s over {report.stop_distance * 1e3:.2f} mm"
                  + (f"; watchdog acted {report.detect_delay * 1e3:+.1f} ms from the buffer "
                     "running dry" if report.detect_delay is not None else ""))
        if tr and "force_mean" in tr:
            print(f"  iiwa14: tangential error rms {tr['tangential_rms'] * 1e3:.3f} mm, max "
                  f"{tr['tangential_max'] * 1e3:.3f} mm; orientation rms "
                  f"{math.degrees(tr['orientation_rms']):.3f} deg; contact force (20 ms mean, "
                  f"over the {tr['contact_seconds']:.2f} s of contact; approach "
                  f"{tr['approach_seconds']:.2f} s and retreat {tr['retreat_seconds']:.2f} s apart) "
                  f"{tr['force_mean']:.2f} +- {tr['force_std']:.2f} N, "
                  f"{100 * tr['force_within']:.1f} % within {tr['force_target']:.0f} N +- 30 %; "
                  f"{tr['violations']} joint-limit violations (speed margin "
                  f"{100 * tr['speed_margin']:.0f} %, torque margin {100 * tr['torque_margin']:.0f} %)")
        elif tr:
            print(f"  tracking error: position rms {tr['position_rms'] * 1e3:.3f} mm, max "
                  f"{tr['position_max'] * 1e3:.3f} mm; orientation rms "
                  f"{tr['orientation_rms']:.4f} rad, max {tr['orientation_max']:.4f} rad")
    if path is not None:
        print(f"recording: {path}")
        if args.plot:
            from meshdmp.apps.plots import plot_recording

            for w in plot_recording(path, Path(args.plot)):
                print(f"wrote {w}")
    elif args.plot:
        print("--plot needs --record")
    return 0 if report.outcome == "completed" else 1
