"""The one exception type the CLI turns into a clean message and a non-zero exit."""


class UserError(Exception):
    """Bad input from a user (file, flag, data): ``str()`` is the whole message to print.

    Raise it (or a subclass) wherever a person can fix the cause; the CLI prints it without a
    traceback and exits with :attr:`exit_code`.
    """

    exit_code = 2
