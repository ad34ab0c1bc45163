"""Errors raised for bad user input. Imports nothing heavy: the NumPy bridge uses it too."""


class ConfigError(ValueError):
    """A scenario, gains file or argument is invalid.

    The message is one line that names the problem and, where there is a fixed set, the valid
    choices. The command-line interface prints it as ``smcjax: error: <message>`` and exits
    with status 2.
    """
