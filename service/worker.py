"""Worker processes that claim and run jobs."""
