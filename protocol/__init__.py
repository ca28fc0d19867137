"""meshdmp.protocol: key expressions (``keys``), JSON requests and replies (``messages``),
binary set-point chunks and stream control messages (``setpoints``). No session code;
the documentation for clients in any language is ``protocol/README.md``."""
