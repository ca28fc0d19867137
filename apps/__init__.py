"""meshdmp.apps: the command front-ends and applications (the top layer).

``cli`` is the ``meshdmp`` dispatcher; each command's module (``library_cmds``: demo, fit,
rollout; ``inspect_cmd``; ``serve``: serve, router; ``client_cmds``: meshes, skills, plan,
stream, stop, warmup; ``bridge_cmd``; ``gui_cmd``; ``paper_cmd``) is imported only when its
command runs. ``demo`` is the service demo (``meshdmp demo``; the server process it starts:
``meshdmp.server.process``), ``paper`` reproduces the paper's experiments (``paper_geometry``,
``paper_fender``, ``paper_iiwa``; their set-ups and measurements are the core's
``meshdmp.experiment``), ``plots`` draws every picture (the only matplotlib user). Tests import
an application only to test it (tests/unit/test_layers.py, ``app-in-tests``). Apps assemble
the layers below (core ``meshdmp``, ``meshdmp.protocol``, ``meshdmp.server``,
``meshdmp.client``); nothing below imports them.
"""
