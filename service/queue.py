"""The SQL job queue: enqueue, claim with a lease, fence results."""
