"""The swarm's network side: the Zenoh bus (``bus``, the only module that imports ``zenoh``), key
expressions (``keys``), the wire messages and their strict decoder (``messages``), membership
from liveliness tokens, access control and the development PKI. May import: ``agent.errors``,
``planners``."""
