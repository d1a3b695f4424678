"""The ``activestereo`` command line: one thin layer that parses, calls the library, shows
progress and writes files. :mod:`experiments.cli.main` holds the parser and the error
handling; one module per subcommand (``HELP``, ``add_arguments(parser)``, ``run(args)``)."""

from experiments.cli.main import COMMANDS, CommandParser, build_parser, main, run_command

__all__ = ["COMMANDS", "CommandParser", "build_parser", "main", "run_command"]
