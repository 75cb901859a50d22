"""Whether a design is the paper's own example (specs/paper.yaml), whose output may cite the
paper's figures and rounding; a user's own spec gets output that reads as theirs."""

from __future__ import annotations

PAPER_NAME = "paper"


def is_paper(name: str) -> bool:
    """True for the plant name of the shipped example of the paper's Section IV."""
    return name == PAPER_NAME
