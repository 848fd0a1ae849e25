"""Physics simulation: Newton worlds of an A0509-class arm executing skills on cubes."""

from batchlfd.execute.sim.worlds import ArmWorlds, Observation, SimConfig, SimError
from batchlfd.kernels.skills import SkillKind, SkillStatus

__all__ = ["ArmWorlds", "Observation", "SimConfig", "SimError", "SkillKind", "SkillStatus"]
