"""REST routes under /v1 (thin: logic lives in service.jobs, service.queue, service.results)."""
