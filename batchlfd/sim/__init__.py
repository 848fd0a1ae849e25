"""Physics simulation: Newton worlds of an A0509-class arm executing skills on cubes."""

from batchlfd.kernels.skills import SkillKind, SkillStatus
from batchlfd.sim.worlds import ArmWorlds, Observation, SimConfig, SimError

__all__ = ["ArmWorlds", "Observation", "SimConfig", "SimError", "SkillKind", "SkillStatus"]
