"""The importer's one error."""

from __future__ import annotations


class GtampImportError(ValueError):
    """A recording (or robot-pose file) that cannot be imported; the message says what and where."""
