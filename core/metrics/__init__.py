"""core.metrics."""
