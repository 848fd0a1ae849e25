"""How fast, on what? The benchmarks behind ``batchlfd bench``."""
