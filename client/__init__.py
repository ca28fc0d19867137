"""meshdmp.client."""
