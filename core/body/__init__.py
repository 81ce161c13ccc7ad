"""core.body."""
