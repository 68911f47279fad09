"""The ``shadecheck`` command line: :mod:`.main` and one module per subcommand.

Commands import the library; nothing in the library imports a command.
"""
