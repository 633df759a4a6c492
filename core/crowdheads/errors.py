"""Errors a user can cause.  The CLI prints their message (no traceback) and exits 2."""


class UserError(Exception):
    """A mistake in the user's input: the message says which file, which field, what to try."""
