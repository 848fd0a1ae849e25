"""Textual terminal UI of batchlfd (installed as ``batchlfd.tui``)."""
