"""The plan for other tools: QGroundControl ``.plan`` files, GeoJSON, and the plan's picture.
May import: ``agent.errors``, ``agent.mission``, ``planners``."""
