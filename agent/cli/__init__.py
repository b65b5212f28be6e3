"""The ``swarmplan`` command line: ``main`` dispatches to one module per sub-command. The top
wing: it may import any other, lazily, so that ``swarmplan --help`` starts fast."""
