"""The exception types for problems a person can fix (bad files, bad arguments, absent vehicles)."""


class UserError(Exception):
    """An error whose message is a complete sentence for the person running the tool.

    The CLI prints it on one line and exits with :attr:`exit_status` (2: the input was wrong),
    without a traceback. Name the file, the field or the vehicle, and say what was expected, so
    that the message alone is enough to act.
    """

    exit_status = 2


class MissionFailedError(UserError):
    """The input was right but the mission could not be flown (a vehicle not ready, a refused arm):
    the CLI exits 1, as for a flight that failed, not 2 as for a bad mission file."""

    exit_status = 1
