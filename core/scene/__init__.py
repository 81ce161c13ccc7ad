"""core.scene."""
