"""The autopilot side: the MAVSDK adapter (``vehicle``, the only module that imports ``mavsdk``),
trajectory <-> mission items (``mission_items``) and the safety gate every mission passes before
upload. May import: ``agent.errors``, ``planners``."""
