"""The project's one exception type for errors a user can cause."""

from __future__ import annotations


class WaterborneError(Exception):
    """A user-caused error: bad scenario file, bad CLI argument, infeasible input.

    The message names the file, the key and what was expected, so that a user can
    fix the input without reading the code.
    """


class ScenarioError(WaterborneError):
    """A scenario file that does not validate; ``problems`` lists every problem found.

    ``warnings`` holds what the file would also have been warned about (``validate``
    prints both); they are not part of the message.
    """

    def __init__(self, path: str, problems: list[str], warnings: list[str] | None = None):
        self.path = str(path)
        self.problems = list(problems)
        self.warnings = list(warnings or [])
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{self.path}: {len(self.problems)} problem(s)\n{lines}")
