"""batchlfd: learning robot planning tasks from human demonstrations, checked in batch.

The planning model (scenes, predicates, episodes, action schemas, plans) is plain Python;
Warp appears only in :mod:`batchlfd.kernels`, :mod:`batchlfd.predicates` and the simulation.
"""

__version__ = "0.1.0"
