"""The exceptions of unspool: what the command line reports as exit codes 2 and 1."""

from __future__ import annotations

from typing import Optional


class UnspoolError(Exception):
    """An error that stopped the work: I/O or internal (the command line's exit code 1).

    The message is the command line's ``error:`` line, causes included.
    """


class Refused(UnspoolError, ValueError):
    """The input was refused, and nothing was run or written (the command line's exit code 2).

    A scenario, an override, a directory that holds another grid, a grid whose
    points are one run. Where a scenario error names them:

    - ``file``: the scenario file;
    - ``key``: the key refused (for an override, the ``KEY=VALUE`` given);
    - ``reason``: the rule it breaks.
    """

    def __init__(
        self,
        message: str,
        file: Optional[str] = None,
        key: Optional[str] = None,
        reason: Optional[str] = None,
    ) -> None:
        super().__init__(message)
        self.file = file
        self.key = key
        self.reason = reason
