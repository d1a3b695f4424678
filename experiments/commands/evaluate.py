"""`activestereo evaluate` (placeholder until its issue lands)."""

HELP = "not implemented yet"


def add_arguments(parser):
    pass


def run(args):
    raise NotImplementedError("activestereo evaluate is not implemented yet")
