"""BuildError: a spec that validates but cannot be turned into a simulation model."""

from __future__ import annotations


class BuildError(ValueError):
    """A spec value that passed validation cannot be built; `problems` holds one line per
    problem, each starting with the spec field path (like SpecError)."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems
