"""meshdmp.protocol."""
