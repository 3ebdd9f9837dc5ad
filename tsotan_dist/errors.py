"""Errors every part of the command line shares."""


class UserError(Exception):
    """Bad input from the user: reported as one line on stderr, exit code 2 (`tsotan_dist.cli.main`)."""
