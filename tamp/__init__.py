"""Symbolic tier: PDDL domains, the semantic-attachment loop, plan validation and the CLI."""
