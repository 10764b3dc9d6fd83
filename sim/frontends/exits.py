"""Exit codes: 0 finished, 1 a run that ended early (its outputs are still written), 2 bad
input, 130 interrupted."""

from __future__ import annotations

EXIT_OK, EXIT_EARLY, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def exit_code(status: str) -> int:
    if status == "finished":
        return EXIT_OK
    if status == "interrupted":
        return EXIT_INTERRUPTED
    return EXIT_EARLY


def exit_code_of(statuses) -> int:
    """One exit code for several runs: interrupted if any was, else the worst."""
    codes = {exit_code(s) for s in statuses}
    return EXIT_INTERRUPTED if EXIT_INTERRUPTED in codes else max(codes, default=EXIT_OK)
