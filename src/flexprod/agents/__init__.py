"""The intelligence layer: LLM backends, prompts, manager and operator agents, verifier, built-in planner."""
