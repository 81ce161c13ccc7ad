"""ExecHOI service package."""
