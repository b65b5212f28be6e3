"""``swarmplan sim``: a whole swarm on one machine for development (orchestrator, fault
schedule, process supervision, live status, report and picture). It starts agents and vehicles
as processes. May import every wing but ``agent.cli``."""
