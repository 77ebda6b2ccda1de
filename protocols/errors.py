"""The one exception type for problems a person can fix (bad files, bad arguments, absent vehicles)."""


class UserError(Exception):
    """An error whose message is a complete sentence for the person running the tool.

    The CLI prints it on one line and exits non-zero, without a traceback. Name the file, the
    field or the vehicle, and say what was expected, so that the message alone is enough to act.
    """
