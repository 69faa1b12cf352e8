"""The MES: orders, dispatch of skills to operator agents, execution, tracking in SQLite."""

from flexprod.mes.executor import Mes, MesConfig, order_summary
from flexprod.mes.store import OrderStore

__all__ = ["Mes", "MesConfig", "OrderStore", "order_summary"]
