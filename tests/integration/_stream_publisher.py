"""A stand-in set-point server for the bridge tests (run as a separate process).

It speaks the wire protocol (:mod:`meshdmp.protocol.setpoints`) on a real zenoh
peer session listening on loopback, optionally declares a server liveliness
token, records what it sends with a :class:`~meshdmp.protocol.recording.Recorder` (like
the server does), and streams a circle of set-points in real time:

    python _stream_publisher.py '{"listen": "tcp/127.0.0.1:PORT", "stream_id": "s1", ...}'

It prints ``ready`` once declared, waits for ``go`` on stdin, waits for a
subscriber, prints ``streaming`` and sends. A test kills it with SIGKILL.

``"rogue": [[seq, kind], ...]`` with ``"rogue_listen": ENDPOINT``: a second session
(another participant, listening on its own endpoint) publishes, in the place of
record ``seq``, a corrupt one on the same set-point key; the stream itself then
lacks that record. Kinds: ``nan`` (position NaN), ``jump`` (1 m off), ``future``
(seq 100,000 ahead), ``past`` (a copy of record 10), ``other_stream`` (another
stream's record: the same motion on a circle 3 cm wider).
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np


def rogue_record(rec, seq: int, kind: str, rate: float):
    """The corrupt record a rogue publishes in the place of ``rec[seq]``."""
    r = rec[seq:seq + 1].copy()
    if kind == "nan":
        r["position"][0, 0] = float("nan")
    elif kind == "jump":
        r["position"][0, 0] += 1.0
    elif kind == "future":
        r["seq"] += 100_000
    elif kind == "past":
        r = rec[10:11].copy()
    elif kind == "other_stream":
        r["position"] = records(len(rec), rate, radius=0.08)[seq:seq + 1]["position"]
    else:
        raise ValueError(kind)
    r["flags"] = 0
    return r


def records(n: int, rate: float, radius: float = 0.05, freq: float = 0.5):
    from meshdmp.protocol import setpoints

    t = np.arange(n) / rate
    w = 2 * math.pi * freq
    P = np.stack([radius * np.cos(w * t), radius * np.sin(w * t), np.zeros(n)], 1)
    V = np.stack([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), np.zeros(n)], 1)
    Q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    N = np.tile([0.0, 0.0, 1.0], (n, 1))
    return setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P, Q, N, V, last=True)


def main(opts: dict) -> None:
    import zenoh

    from meshdmp.protocol.zconfig import make_config
    from meshdmp.protocol import keys
    from meshdmp.protocol import setpoints
    from meshdmp.protocol.recording import Recorder

    n, rate, chunk = opts["n"], opts.get("rate", 1000.0), opts.get("chunk", 10)
    lead = opts.get("lead", 0.05)
    rec = records(n, rate)
    for seq, field, value in opts.get("inject", []):  # raw edits, bypassing validation
        rec[field][seq] = value
    conf = make_config(mode="peer", listen=[opts["listen"]], connect=[], multicast=False,
                       extra={"transport/link/tx/lease": 1000})
    recorder = Recorder(opts["record"], t0_ns=None) if opts.get("record") else None
    rogue = {int(s): kind for s, kind in opts.get("rogue", [])}
    rogue_session = rogue_pub = None
    if rogue:
        rogue_session = zenoh.open(make_config(mode="peer", listen=[opts["rogue_listen"]],
                                               connect=[], multicast=False))
        rogue_pub = rogue_session.declare_publisher(
            keys.setpoints_key(opts["stream_id"]), express=True,
            congestion_control=zenoh.CongestionControl.BLOCK)
    with zenoh.open(conf) as session:
        token = None
        if opts.get("server_id"):
            token = session.liveliness().declare_token(keys.server_token(opts["server_id"]))
        pub = session.declare_publisher(keys.setpoints_key(opts["stream_id"]),
                                        express=True, priority=zenoh.Priority.REAL_TIME,
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        ctl = session.declare_publisher(keys.control_key(opts["stream_id"]))
        print("ready", flush=True)
        sys.stdin.readline()
        deadline = time.monotonic() + 10
        while not (pub.matching_status.matching and (rogue_pub is None or
                                                     rogue_pub.matching_status.matching)) \
                and time.monotonic() < deadline:
            time.sleep(0.005)
        start_wall = time.time_ns()
        hdr = dict(stream_id=opts["stream_id"], rate_hz=rate, chunk_size=chunk, n_setpoints=n,
                   start_time_ns=start_wall, mesh="plane", skill="test", lead_ns=int(lead * 1e9),
                   server=opts.get("server_id") or "")
        ctl.put(setpoints.StreamHeader(**hdr).encode())
        print("streaming", flush=True)
        t0 = time.perf_counter() + lead  # stream time 0
        for s in range(0, n, chunk):
            target = t0 + rec["t_ns"][s] / 1e9 - lead
            remaining = target - time.perf_counter()
            if remaining > 0.0005:
                time.sleep(remaining - 0.0005)
            while time.perf_counter() < target:
                pass
            part = rec[s:s + chunk]
            lo = s
            for slot in sorted(k for k in rogue if s <= k < s + chunk):
                if slot > lo:
                    pub.put(setpoints.encode_chunk(rec[lo:slot]))
                rogue_pub.put(setpoints.encode_chunk(rogue_record(rec, slot, rogue[slot], rate)))
                lo = slot + 1
            if lo < s + chunk and lo < n:
                pub.put(setpoints.encode_chunk(rec[lo:s + chunk]))
            if recorder is not None:
                now = recorder.now()
                recorder.record_setpoints(now + (part["t_ns"] - part["t_ns"][0]) / 1e9,
                                          part["position"], part["orientation"])
        ctl.put(setpoints.StreamEnd(last_seq=n - 1, stream_id=opts["stream_id"],
                             server=opts.get("server_id") or "").encode())
        print("done", flush=True)
        time.sleep(opts.get("linger", 0.3))  # (a node forwarding for others stays a while)
        if token is not None:
            token.undeclare()
    if rogue_session is not None:
        rogue_session.close()
    if recorder is not None:
        recorder.close()


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))
