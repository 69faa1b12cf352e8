"""The intelligence layer: LLM backends, prompts, manager and operator agents,
the verifier and the built-in planner."""

__all__: list[str] = []
