"""Subcommands of the ``tamp`` CLI, one module each (see :mod:`tamp.tools.cli`)."""
