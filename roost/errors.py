"""The one exception type that means "your input is wrong" (exit status 2, one-line message)."""


class InputError(ValueError):
    """Bad input from a user or a file: the message is one line that names what is wrong."""
