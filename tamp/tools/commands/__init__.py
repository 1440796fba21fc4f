"""Subcommands of the ``tamp`` CLI: one grammar module each (its parser and help texts, light),
whose action is in :mod:`tamp.tools.commands.run` (see the start-up rule in
:mod:`tamp.tools.cli`)."""
