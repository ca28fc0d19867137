"""meshdmp.server."""
