"""The one exception type that reaches the user as a one-line message with exit code 2."""


class EmpcError(Exception):
    """Bad input (unknown name, malformed spec, missing or corrupt trace): exit code 2."""
