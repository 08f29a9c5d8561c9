"""Progress bars for anything that takes more than a few seconds.

A thin wrapper over ``rich.progress`` that writes to stderr (so ``--json``
output on stdout stays clean) and disappears when the task ends.
"""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn


class SimProgress:
    """A progress bar over a known total (simulated seconds, trials...).

    Args:
        total: the amount of work.
        description: a few words shown left of the bar.
        unit: the unit of ``total`` shown after the count.
    """

    def __init__(self, total: float, description: str = "working", unit: str = "s") -> None:
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.1f}/{task.total:.1f} " + unit),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        )
        self._progress.start()
        self._task = self._progress.add_task(description, total=total)

    def update(self, advance: float) -> None:
        """Advance the bar by ``advance`` units."""
        self._progress.update(self._task, advance=advance)

    def close(self) -> None:
        """Remove the bar."""
        self._progress.stop()
