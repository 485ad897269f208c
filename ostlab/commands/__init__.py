"""The commands of the ``ostlab`` CLI, one module per topic, each exporting ``COMMANDS``.

``ostlab.cli.COMMAND_REGISTRY`` names each command's module here; the CLI imports a module only when
its command runs (R1950), so nothing is imported by this package itself.
"""
