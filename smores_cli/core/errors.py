"""One exception tree for smores.

Every error a user can cause is a :class:`SmoresError`; the CLI turns it into a
single line on stderr (``file:line: field: message (expected ...)``) and exit
code 1.  The core raises :class:`InputError` for bad topologies/poses and
:class:`PlanningError` when a valid input admits no plan; executors (later
issues) raise :class:`ExecutionError`.
"""

from __future__ import annotations

__all__ = ["ExecutionError", "InputError", "PlanningError", "SmoresError"]


class SmoresError(Exception):
    """Root of every smores error.

    Parameters
    ----------
    message : str
        What is wrong, in one sentence.
    file : str, optional
        The file the problem is in (``<stdin>`` for standard input).
    field : str, optional
        Dotted/indexed path of the offending field, e.g. ``connections[2].face_a``.
    line : int, optional
        1-based line in ``file`` where the field is, when known.
    expected : str, optional
        What would have been accepted.
    subject : str, optional
        Which input the core found at fault when it does not know the file:
        ``"topology"`` or ``"poses"``; the I/O edge maps it to a file.
    """

    def __init__(self, message, *, file=None, field=None, line=None, expected=None, subject=None):
        super().__init__(message)
        self.message = message
        self.file = file
        self.field = field
        self.line = line
        self.expected = expected
        self.subject = subject

    def located(self, *, file=None, line=None):
        """Return a copy of this error with the file (and line) filled in where missing."""
        return type(self)(self.message, file=self.file or file, field=self.field, line=self.line or line,
                          expected=self.expected, subject=self.subject)

    def one_line(self) -> str:
        """Format as ``file:line: field: message (expected ...)``."""
        parts = []
        if self.file:
            parts.append(f"{self.file}:{self.line}" if self.line else self.file)
        if self.field:
            parts.append(self.field)
        text = self.message
        if self.expected:
            text += f" (expected {self.expected})"
        parts.append(text)
        return ": ".join(parts)

    def __str__(self) -> str:
        return self.one_line()


class InputError(SmoresError):
    """A topology, poses file or document is malformed or violates the model."""


class PlanningError(SmoresError):
    """The input is well formed but no plan exists (e.g. no helper for LEFT/RIGHT docking)."""


class ExecutionError(SmoresError):
    """Executing a plan failed (simulation or hardware)."""
