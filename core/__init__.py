"""ExecHOI core package."""
