"""Scenario files and recorded demonstrations shipped with batchlfd (data, not code)."""
