"""Decoding the wire messages: this tree beside a baseline tree, in one run.

``python tests/benchmarks/bench_protocol_decode.py --baseline DIR`` (DIR: a checked-out,
set-up tree of the previous commit, with its own ``.venv``) times, in a fresh process per
tree and round (rounds interleaved, so both trees see the same machine load):

* the decode of a 100,000-sample fit request (``FitRequest.decode`` of the JSON bytes of a
  recorded demonstration, 7 MB: the largest request the protocol allows, 8 MiB), the same
  bytes for both trees;
* its encode (what a client does), and the decode of a small plan request and of a stream
  header (per-message overhead).

Each figure is the median of ``MESHDMP_BENCH_REPEAT`` (default 3) x 5 calls within a
process; the table prints both trees and the ratio (this / previous). Under pytest
(``make bench``) the baseline comes from ``MESHDMP_BASELINE`` (else this tree alone).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[2]
N_SAMPLES = 100_000
ROUNDS = 3

#: run in each tree's own interpreter: only the public API both trees share
WORKER = r"""
import json, statistics, sys, time
from pathlib import Path
import meshdmp
from meshdmp.protocol import messages, setpoints

fit = Path(sys.argv[1]).read_bytes()
plan = Path(sys.argv[2]).read_bytes()
header = Path(sys.argv[3]).read_bytes()
repeat = int(sys.argv[4])

def med(fn, k=5):
    out = []
    for _ in range(repeat * k):
        t0 = time.perf_counter(); fn(); out.append(time.perf_counter() - t0)
    return statistics.median(out)

req = messages.FitRequest.decode(fit)
assert len(req.demo.t) == len(req.demo.positions) == %d
print(json.dumps({
    "meshdmp": str(Path(meshdmp.__file__).parent),
    "fit_decode": med(lambda: messages.FitRequest.decode(fit)),
    "fit_encode": med(lambda: req.encode()),
    "plan_decode": med(lambda: messages.PlanRequest.decode(plan), 200),
    "header_decode": med(lambda: setpoints.decode_control(header), 200),
}))
""" % N_SAMPLES


def payloads(folder: Path) -> list[Path]:
    """The request bytes both trees decode: a 100k-sample recorded fit request (a noisy
    figure-8 at 1 kHz, float64 values as any JSON encoder writes them), a plan request with
    a tool and limits, a stream header."""
    rng = np.random.default_rng(11)
    t = np.arange(N_SAMPLES) * 1e-3
    w = 2 * np.pi / 2.0
    X = np.stack([0.1 * np.cos(w * t), 0.05 * np.sin(2 * w * t), np.zeros_like(t)], axis=1)
    X += rng.normal(scale=1e-4, size=X.shape)
    fit = {"version": 1, "demo": {"t": t.tolist(), "positions": X.tolist()}, "name": "bench"}
    plan = {"version": 1, "skill": "sk_0123456789abcdef", "start": [0.1, 0.0, 0.0],
            "duration": 15.0, "dt": 0.001, "tool": {"radius": 0.02, "every": 10},
            "limits": {"max_speed": 0.5}, "time_scaling": True}
    header = {"version": 1, "type": "header", "stream_id": "s-1", "rate_hz": 1000.0,
              "chunk_size": 10, "n_setpoints": 15001, "start_time_ns": 1700000000000000000,
              "mesh": "paper_surface", "skill": "sk_0123456789abcdef", "frame_id": "world",
              "lead_ns": 50000000, "server": "srv-host-1a2b3c"}
    paths = []
    for name, obj in (("fit", fit), ("plan", plan), ("header", header)):
        p = folder / f"{name}.json"
        p.write_text(json.dumps(obj))
        paths.append(p)
    return paths


def run_tree(tree: Path, files: list[Path], repeat: int) -> dict[str, float | str]:
    """One fresh process of ``tree``'s interpreter timing the decodes."""
    python = tree / ".venv" / "bin" / "python"
    done = subprocess.run([str(python), "-c", WORKER, *map(str, files), str(repeat)],
                          capture_output=True, text=True, cwd=tree, timeout=600,
                          env={**os.environ, "PYTHONPATH": ""})
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: {done.stderr[-2000:]}")
    out: dict[str, float | str] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def main(baseline: Path | None, rounds: int = ROUNDS) -> list[list[str]]:
    from benchutil import REPEAT, fmt_ratio, fmt_time, print_table

    trees = {"this": HERE} | ({"previous": baseline} if baseline is not None else {})
    runs: dict[str, list[dict[str, float | str]]] = {k: [] for k in trees}
    with tempfile.TemporaryDirectory() as tmp:
        files = payloads(Path(tmp))
        size = files[0].stat().st_size
        for _ in range(rounds):  # interleaved: both trees under the same load
            for name, tree in trees.items():
                runs[name].append(run_tree(tree, files, REPEAT))
    for name, tree in trees.items():  # each process imported its own tree's meshdmp
        assert Path(str(runs[name][0]["meshdmp"])).resolve() == (tree / "meshdmp").resolve()
    measures = [("fit_decode", f"decode of a {N_SAMPLES:,}-sample fit request "
                               f"({size / 1e6:.1f} MB)"),
                ("fit_encode", "encode of that request (client side)"),
                ("plan_decode", "decode of a plan request (tool, limits)"),
                ("header_decode", "decode of a stream header")]
    rows = []
    for key, label in measures:
        this = float(np.median([float(r[key]) for r in runs["this"]]))
        if baseline is None:
            rows.append([label, "-", fmt_time(this), "-"])
            continue
        prev = float(np.median([float(r[key]) for r in runs["previous"]]))
        rows.append([label, fmt_time(prev), fmt_time(this), fmt_ratio(this / prev)])
    print_table(f"Protocol decoding: this tree vs {baseline or 'no baseline'} "
                f"(median of {rounds} processes per tree, interleaved)",
                ["measure", "previous", "this tree", "ratio"], rows,
                notes=["ratio = this / previous; < 1 is faster"])
    return rows


def test_protocol_decode_speed():
    base = os.environ.get("MESHDMP_BASELINE")
    main(Path(base) if base else None)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    args = sys.argv[1:]
    main(Path(args[args.index("--baseline") + 1]).resolve() if "--baseline" in args else None)
