"""`activestereo reproduce` (placeholder until its issue lands)."""

HELP = "not implemented yet"


def add_arguments(parser):
    pass


def run(args):
    raise NotImplementedError("activestereo reproduce is not implemented yet")
