"""core.ergonomics."""
