"""Reading recordings for the tools: any file, finished or cut short, with one clear error."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from schemas.errors import RailstepError
from services.common.mcap_log import RawRecord, check_mcap_file, is_complete, iter_raw_records

EXIT_BAD_INPUT = 2


class LogToolError(RailstepError):
    """Input the log tools refuse (unknown topic, nothing to plot, ...): one line, exit 2."""


@dataclass
class Reading:
    """Iterates one recording; after iterating, ``truncated_after`` says whether (and after how
    many messages) a file cut short ended, and ``error`` why."""

    path: Path
    complete: bool = field(init=False)
    truncated_after: int | None = field(init=False, default=None)
    error: str | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        check_mcap_file(self.path)
        self.complete = is_complete(self.path)

    def records(self, topics: Iterable[str] | None = None) -> Iterator[RawRecord]:
        """The recording's raw records, in file order, optionally only ``topics``; a file cut short
        ends at its last complete chunk and sets ``truncated_after`` and ``error``."""

        def on_truncated(count: int, error: BaseException) -> None:
            self.truncated_after = count
            self.error = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__

        yield from iter_raw_records(self.path, topics=topics, on_truncated=on_truncated)

    def truncation_note(self) -> str | None:
        """One line for stderr when the file was not closed cleanly, else None."""
        if self.complete:
            return None
        read = "" if self.truncated_after is None else f" ({self.truncated_after} messages)"
        return (
            f"note: {self.path} was not closed cleanly: read linearly up to its last complete "
            f"chunk{read}"
        )
