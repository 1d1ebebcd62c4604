"""Closing: the ``with`` protocol of everything railstep opens and closes (buses, logs)."""

from abc import ABC, abstractmethod
from typing import Self


class Closing(ABC):
    """A resource used as ``with resource:``, closed on leaving the block (also on error)."""

    @abstractmethod
    def close(self) -> None:
        """Release what the resource holds; a second call does nothing."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
