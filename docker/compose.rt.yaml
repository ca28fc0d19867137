# Real-time limits, as an override of compose.yaml:
#   docker compose -f docker/compose.yaml -f docker/compose.rt.yaml -p meshdmp up
# lets the non-root streamer thread (server) and the bridge's 1 kHz loop take SCHED_FIFO:
# send lateness p99 ~1 us instead of ~3.5 ms under load (tests/benchmarks/bench_load.py).
# A host that refuses it fails the container's start ("error setting rlimit type 14:
# operation not permitted"): run without this file there; each service then logs that it
# runs at normal priority ("meshdmp serve: streamer threads get ...", the bridge's "loop:"
# line), and the status reply's "realtime" says so per stream.
services:
  server:
    ulimits:
      rtprio: 95
  bridge:
    ulimits:
      rtprio: 95
