"""meshdmp.apps: the command front-ends and applications (the top layer).

``cli`` is the ``meshdmp`` dispatcher; each command's module (``library_cmds``: demo, fit,
rollout; ``inspect_cmd``; ``serve``: serve, router; ``client_cmds``: meshes, skills, plan,
stream, stop, warmup; ``bridge_cmd``; ``gui_cmd``; ``paper_cmd``) is imported only when its
command runs. ``demo`` is the service demo (``meshdmp demo``), ``paper`` reproduces the
paper's experiments, ``plots`` draws the pictures (the only matplotlib user). Apps assemble
the layers below (core ``meshdmp``, ``meshdmp.protocol``, ``meshdmp.server``,
``meshdmp.client``); nothing below imports them.
"""
