"""The plant for MCP hosts (``flexprod mcp``): an MCP server that is a client of the MES.

``server`` defines the tools, ``resources`` the resources and prompts, ``mes_link`` the one
way out (the MES's API and the AAS server it names), ``session`` who is calling, ``audit``
the trail of tool calls, ``http_app`` the streamable HTTP transport behind the guard, and
``summaries`` what the tools answer.
"""

__all__: list[str] = []
