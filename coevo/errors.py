"""The base of every error that is the user's input (a config, a design, a file, an argument)."""


class InputError(ValueError):
    """Bad input, reported by the CLI as one line naming the problem (exit status 2)."""
