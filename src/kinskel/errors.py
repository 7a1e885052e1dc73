"""kinskel's own exceptions.

Every error that bad input can cause is a :class:`KinskelError`; its message is one line that names the
file, frame or element at fault and what is wrong. The CLI prints it and exits non-zero, with no traceback.
"""


class KinskelError(Exception):
    """Base class of every error kinskel raises on purpose."""


class InputError(KinskelError, ValueError):
    """The input animation (a file or arrays) is malformed: the message says where and how."""


class FormatError(InputError):
    """A file could not be read as the format it claims to be."""


class OutputError(KinskelError, OSError):
    """An output could not be written (unwritable folder, existing result without ``--overwrite``)."""
