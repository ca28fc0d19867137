"""meshdmp.protocol: key expressions (``keys``), JSON requests (``messages``; their fields,
limits and nested objects in ``request_fields``) and replies (``replies``), msgspec Structs
decoded and checked by ``codec``; binary set-point chunks and stream control messages
(``setpoints``); binary plan and geometry parts (``binary_parts``); MCAP recordings
(``recording``: the recorder; its schemas, messages, mesh bytes, reader and salvage in the
``recording_*`` modules; ``recording_check`` checks a recording against Foxglove's official
schemas); and the zenoh session settings both sides use (``zconfig``). The
documentation for clients in any language is ``protocol/README.md``."""
