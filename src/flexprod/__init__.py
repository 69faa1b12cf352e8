"""flexprod: LLM agents plan and control a modular production system through its digital twins.

The packages follow the automation pyramid, bottom up: ``plant`` (simulated field and control
level), ``twin`` (Asset Administration Shells), ``agents`` (manager and operator agents, the
verifier, the built-in planner), ``mes`` (orders and execution), ``cli`` and ``bench``.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
