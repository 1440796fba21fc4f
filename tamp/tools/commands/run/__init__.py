"""The actions of the ``tamp`` subcommands, one module each (``run(args) -> int``): imported by
:func:`tamp.tools.cli.main` only when their command runs, so they import what they need at
their top (their grammar is in :mod:`tamp.tools.commands`)."""
