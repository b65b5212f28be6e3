"""The operator's mission YAML: pydantic schema, cross-field checks, and the frozen domain objects
the agent runs on (``config.Mission``). May import: ``agent.errors``, ``planners``.
``load`` reads a mission in a child process so that the agent process never imports pydantic."""
