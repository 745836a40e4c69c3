"""Errors that are the user's to fix: the CLI prints them in one line and exits with status 2."""


class UserError(Exception):
    """Bad input from the user (an argument, a profile, a file); the message says what and where."""
