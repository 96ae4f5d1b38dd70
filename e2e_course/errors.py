"""One base class for every error that is the user's to fix (bad option, file or setting).

The command line prints these as one line (``e2e-course CMD: error: ...``, exit 2) instead of
a traceback; anything else is a bug and keeps its traceback.
"""


class CourseError(Exception):
    """A problem with the input, a file or the set-up, explained in the message."""
