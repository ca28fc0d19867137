"""meshdmp.server: the planning service (``meshdmp serve``).

``service.Server`` wires zenoh queryables to the request handlers (``handlers``), runs
numerics in worker processes (``workers``) and streams in a streamer process
(``streaming``); skills live in SQLite (``store``); configuration in TOML (``config``);
``process`` runs ``meshdmp serve`` as a child process (the demo, the tests).
The command (``meshdmp serve``) is :mod:`meshdmp.apps.serve`; the wire protocol is in
``meshdmp.protocol``.
"""
