"""ExecHOI planner_ui package."""
