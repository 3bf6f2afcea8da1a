"""Errors and warnings raised while reading or cleaning keypoint files."""

from __future__ import annotations


class KeypointsError(ValueError):
    """Bad keypoint input: the message names the file and what was wrong and what was expected."""


class KeypointsWarning(UserWarning):
    """Something in a keypoint file that was kept but deserves a look (e.g. a gap left unfilled)."""
