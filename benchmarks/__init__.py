"""jaxrl's benchmark suites (run with ``python -m benchmarks``)."""
