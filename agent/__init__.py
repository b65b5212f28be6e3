"""The onboard swarm agent and its operator tools, in wings (subpackages) by what they are.

Wings, lowest first; a wing imports only from wings below it (``tests/test_layers.py``):

=============  ===========================================================================
``errors``     the one error hierarchy (:class:`agent.errors.AgentError`)
``mission``    the operator's mission YAML: schema, cross-field checks, frozen domain objects
``swarm``      the Zenoh side: bus (the only ``zenoh`` import), keys, wire messages,
               membership, access control, certificates
``autopilot``  the PX4 side: vehicle adapter (the only ``mavsdk`` import), mission items,
               the safety gate
``protocol``   pure decisions of a planning round: epoch agreement, the round's inputs,
               reaction horizon, departure
``runtime``    one UAV's agent: its lifecycle and collaborators, the swarm link, clocks,
               events, systemd notification
``export``     the plan for other tools: QGroundControl, GeoJSON, a picture
``watch``      the operator's read-only live view: observer model, snapshot JSON, web server
``sim``        the local swarm for development: orchestrator, faults, processes, report
``cli``        the ``swarmplan`` commands (top: may import any wing)
=============  ===========================================================================

``planners`` (pure algorithms) is below all of them; nothing here is imported by it.
"""
