"""Errors users see: one line each, naming the file, the YAML path and what to do."""

from __future__ import annotations


class BlockrunError(Exception):
    """Base class; ``exit_code`` is what the CLI returns."""

    exit_code = 1


class DiagramError(BlockrunError):
    """A malformed diagram (exit code 2): ``file:line: yaml.path: problem; suggestion``."""

    exit_code = 2

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        path: str = "",
        suggestion: str = "",
        line: int | None = None,
    ):
        self.message, self.file, self.path = message, file, path
        self.suggestion, self.line = suggestion, line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = self.file or "<diagram>"
        if self.line is not None:
            where += f":{self.line}"
        path = f" {self.path}:" if self.path else ""
        hint = f"; {self.suggestion}" if self.suggestion else ""
        from .yamlio import printable  # control characters of the input escaped (issue 9)

        return printable(" ".join(f"{where}:{path} {self.message}{hint}".split()))


class SimulationError(BlockrunError):
    """A run that stopped early (divergence, exception in a block, Ctrl-C): exit code 1."""

    exit_code = 1
