"""core.draft."""
