"""``meshdmp inspect``: summarise, validate, salvage and plot an MCAP recording."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> None:
    """Add the ``inspect`` sub-command."""
    p = subparsers.add_parser(
        "inspect",
        description="Print what an MCAP recording holds: topics with their schemas and message "
                    "counts, the time span, attachments and metadata. A truncated file (a "
                    "'.mcap.part' left by a crash) is read up to its last complete chunk.")
    p.add_argument("file", help="recording (.mcap, or a .mcap.part leftover)")
    p.add_argument("--plot", metavar="OUT.png",
                   help="write commanded vs followed pose over time to OUT.png and the path on "
                        "the mesh to OUT-3d.png")
    p.add_argument("--validate", action="store_true",
                   help="check every message against the official Foxglove schemas (and the "
                        "JSON schema its channel claims)")
    p.add_argument("--salvage", action="store_true",
                   help="for a .mcap.part: write the recoverable data to a valid .mcap first")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_main)


def _fmt_ns(ns) -> str:
    if ns is None:
        return "-"
    import datetime as dt

    return dt.datetime.fromtimestamp(ns / 1e9, tz=dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f UTC")


def _main(args: argparse.Namespace) -> int:
    from meshdmp.protocol.recording_check import foxglove_errors
    from meshdmp.protocol.recording import read_recording, salvage, summarize

    path = Path(args.file)
    if args.salvage:
        if not path.name.endswith(".part"):
            print(f"{path} is not a .part leftover; nothing to salvage")
        else:
            res = salvage(path)
            if res.output is None:
                print(f"{path}: nothing recoverable ({res.error}); removed")
                return 1
            print(f"salvaged {res.messages} messages from {path} into {res.output}"
                  + (f" (the tail was cut: {res.error})" if res.error else ""))
            path = res.output
    s = summarize(path)
    errors = foxglove_errors(read_recording(path)) if args.validate else None
    if args.json:
        if errors is not None:
            s["validation_errors"] = errors
        print(json.dumps(s, indent=2))
    else:
        state = "complete" if s["complete"] else f"TRUNCATED ({s['error']})"
        print(f"{s['path']}: {state}, {s['messages']} messages, {s['duration_s']:.3f} s "
              f"[{_fmt_ns(s['start_ns'])} .. {_fmt_ns(s['end_ns'])}]")
        width = max([len(t) for t in s["topics"]] + [5])
        print(f"  {'topic':<{width}}  {'schema':<26} {'count':>8}  {'span (s)':>9}")
        for topic, info in s["topics"].items():
            span = (info["last_ns"] - info["first_ns"]) / 1e9 if info["count"] else 0.0
            print(f"  {topic:<{width}}  {info['schema']:<26} {info['count']:>8}  {span:>9.3f}")
        for a in s["attachments"]:
            print(f"  attachment {a['name']} ({a['media_type']}, {a['bytes']} bytes)")
        for name, meta in s["metadata"].items():
            items = ", ".join(f"{k}={v}" for k, v in list(meta.items())[:6])
            print(f"  metadata {name}: {items}")
        if errors is not None:
            if errors:
                print(f"  {len(errors)} schema violations (first ones):")
                for e in errors[:10]:
                    print(f"    {e}")
            else:
                print("  every message validates against the official Foxglove schemas")
    if args.plot:
        from .plots import plot_recording

        written = plot_recording(path, args.plot)
        for w in written:
            print(f"wrote {w}")
        if not written:
            print("nothing to plot (no /setpoints + /robot/pose and no /mesh)")
    return 1 if errors else 0
