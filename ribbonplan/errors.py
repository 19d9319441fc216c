"""The exceptions ribbonplan raises for bad input and unusable outputs.

Every error names the offending field (a dotted path such as ``ribbons[1].start.binormal``),
where known the file it is in, and the problem, so the command line can print it as one line.
"""

from __future__ import annotations


def printable(text: str) -> str:
    """``text`` with each control or other unprintable character (line breaks, a terminal's
    escape sequences) shown as its Python escape (``\\n``, ``\\x1b``), so that a message naming
    a name from an input file prints as one line and runs nothing on the terminal."""
    return "".join(char if char.isprintable() else repr(char)[1:-1] for char in text)


class RibbonplanError(Exception):
    """Base class of every error that is the user's input, not a bug."""


class InputError(RibbonplanError):
    """A scenario or plan field is invalid.

    Attributes:
        field: dotted path of the field, e.g. ``obstacles[0].box.size``; empty for the whole file.
        problem: what is wrong with it, in words.
        file: the file the field is in, when known (else None).
    """

    def __init__(self, field: str, problem: str, file: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.file = file
        parts = [part for part in (file, field, problem) if part]
        super().__init__(": ".join(parts))

    @property
    def without_file(self) -> str:
        """The message without the file's path: ``field: problem``."""
        return ": ".join(part for part in (self.field, self.problem) if part)

    def in_file(self, file: str | object) -> InputError:
        """The same error naming ``file`` (unchanged when it already names one)."""
        if self.file is not None:
            return self
        return type(self)(self.field, self.problem, str(file))


class ScenarioError(InputError):
    """The scenario file is missing, unreadable or invalid."""


class PlanFormatError(InputError):
    """The plan file is missing, unreadable or does not follow ``ribbonplan/plan-1``."""


class WorkLimitError(InputError):
    """The work an input asks for (grid points, sweep samples, ...) is past a documented
    limit of :mod:`ribbonplan.limits`; the message names the limit that allows more."""


class LimitsMissedError(InputError):
    """The organ limits at risk leave V100 below the least asked for (``min_v100``), so the
    dose is not written; the message names the binding limits and the V100 reached."""


class OutputError(RibbonplanError):
    """An output path cannot be used: it is an input, a folder where a file is wanted (or the
    reverse), or not writable.

    Attributes:
        field: the parameter (the command line: its option) or path at fault, e.g. ``out``.
        problem: what is wrong, in words.
    """

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}" if field else problem)
