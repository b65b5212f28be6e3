"""One UAV's agent at run time: the lifecycle (``agent``) and its collaborators, the swarm link
(``link``: bus, membership, decoder and epoch machine wired once), clocks, the event log,
systemd notification. May import: ``agent.errors``, ``agent.mission``, ``agent.swarm``,
``agent.autopilot``, ``agent.protocol``, ``planners``."""
