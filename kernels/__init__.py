"""Warp kernels of batchlfd (installed as ``batchlfd.kernels``)."""
