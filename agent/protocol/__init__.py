"""Pure decisions of the swarm's planning rounds: epoch agreement (``epoch``), the round's
deterministic inputs (``round``), the reaction horizon and the departure. No I/O, no asyncio.
May import: ``agent.errors``, ``agent.mission``, ``agent.swarm`` (messages and keys only),
``planners``."""
