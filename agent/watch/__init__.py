"""``swarmplan watch``: the operator's read-only live view of a flying swarm, in the browser.

An observer on the swarm's bus: it subscribes to every key of the mission, never puts, never
declares a liveliness token (so the agents do not count it as a member), and shows what no
ground station can: the swarm's agreement and its plans.

=================  ========================================================================
``model``          pure: what the observer has heard (States, tokens, announcements,
                   digests, commits, decoder drops), one record per UAV and per round
``picture``        pure: the JSON of ``/api/state`` from the model at an instant (plan
                   positions, ghosts of lost UAVs, deviation, the closest pair, agreement)
``scene``          pure: the mission's geometry in ENU metres for the page (``/api/mission``)
``observer``       the bus side: subscriptions drained into the model
``server``         the aiohttp app: the page, the snapshot, the push stream
``static/``        the page's assets, shipped in the package (offline: no CDN, no tiles)
=================  ========================================================================
"""
