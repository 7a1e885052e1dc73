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


class ParameterError(KinskelError, ValueError):
    """A parameter of the method is of the wrong type or out of its range: the message names the
    parameter, the value given and the values allowed (``name``, ``value`` and ``reason`` hold them)."""

    def __init__(self, name: str, value, reason: str):
        self.name, self.value, self.reason = name, value, reason
        shown = repr(value) if isinstance(value, str) else str(value)
        super().__init__(f"{name}={shown}: {reason}")

    def __reduce__(self):  # pickled with its three parts (batch workers send errors back)
        return type(self), (self.name, self.value, self.reason)
