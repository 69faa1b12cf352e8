"""The MES: orders, dispatch of skills to operator agents, execution, tracking in SQLite."""

__all__: list[str] = []
