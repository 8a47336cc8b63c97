"""The system described once: config, component registry, schedule, executor, metrics."""
