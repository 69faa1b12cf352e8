"""The benchmark: task suites, the harness, reports."""

__all__: list[str] = []
