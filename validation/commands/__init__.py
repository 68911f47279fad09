"""Subcommands of the ``shadecheck`` CLI, one module each."""
