"""Options shared by every subcommand that reads a recording (one registry, rasterio style).

``--salvage``: skip damaged chunks (CRC mismatch, bad lengths, bad compression) instead of
stopping; each skipped chunk is reported with its position and what was in it. Without
it a damaged chunk stops the analysis with one line naming the chunk.
"""
from __future__ import annotations

import sys

__all__ = ["add_salvage_option", "salvage_of", "print_notes"]


def add_salvage_option(p) -> None:
    """Add ``--salvage`` to a subcommand's parser."""
    p.add_argument("--salvage", action="store_true",
                   help="skip damaged chunks of the recording (reported with what they held) instead of "
                        "stopping at the first one")


def salvage_of(args) -> bool:
    """The ``--salvage`` flag of parsed arguments (False when the command has none)."""
    return bool(getattr(args, "salvage", False))


def print_notes(bag, file=None) -> list[str]:
    """Print a recording's integrity notes (no CRCs, skipped chunks) as ``NOTE: ...`` lines
    on stderr; returns them (for ``--json``)."""
    notes = list(getattr(bag, "notes", []) or [])
    for n in notes:
        print(f"NOTE: {n}", file=file or sys.stderr)
    return notes
