"""core.execute."""
