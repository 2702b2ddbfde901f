"""The one exception type users see from rotor_model."""


class RotorModelError(ValueError):
    """
    Bad input or an analysis that cannot be done, in words a user can act on.

    The message names the field, file or part, the offending value and what is
    allowed. The CLI prints it without a traceback and exits with status 2.
    """
