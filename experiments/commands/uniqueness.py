"""`activestereo uniqueness` (placeholder until its issue lands)."""

HELP = "not implemented yet"


def add_arguments(parser):
    pass


def run(args):
    raise NotImplementedError("activestereo uniqueness is not implemented yet")
