"""meshdmp.protocol: key expressions (``keys``), JSON requests and replies (``messages``,
msgspec Structs decoded and checked by ``codec``), binary set-point chunks and stream
control messages (``setpoints``), MCAP recordings
(``recording``; checked against Foxglove's official schemas by ``recording_check``) and the zenoh session settings both sides use (``zconfig``). The
documentation for clients in any language is ``protocol/README.md``."""
