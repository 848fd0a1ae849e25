"""Warp kernels of batchlfd (installed as ``batchlfd.kernels``)."""

import warp as wp

# Library output must stay clean (the CLI prints JSON, the TUI owns the terminal).
wp.config.log_level = wp.LOG_ERROR
