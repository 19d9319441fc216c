"""The exceptions ribbonplan raises for bad input.

Every error names the offending field (a dotted path such as ``ribbons[1].start.binormal``)
and the problem, so the command line can print it as one line.
"""


class RibbonplanError(Exception):
    """Base class of every error that is the user's input, not a bug."""


class InputError(RibbonplanError):
    """A scenario or plan field is invalid.

    Attributes:
        field: dotted path of the field, e.g. ``obstacles[0].box.size``; empty for the whole file.
        problem: what is wrong with it, in words.
    """

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}" if field else problem)


class ScenarioError(InputError):
    """The scenario file is missing, unreadable or invalid."""


class PlanFormatError(InputError):
    """The plan file is missing, unreadable or does not follow ``ribbonplan/plan-1``."""
