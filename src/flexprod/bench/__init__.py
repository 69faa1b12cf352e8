"""The benchmark: task suites, the harness, reports."""
