"""What the rollout benchmarks run: the thesis scenario with the domain learned from its
demonstrations, a perturbation preset, and `SimConfig` overrides given as ``name=value``
(``--set``, or the ``SETS`` environment variable of the benchmark scripts)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def _learned(planner_name: str, domain: str | Path | None = None, robot: str | None = None):
    """The thesis scenario (with `robot` in place of its own, if given), its actions (learned
    from the shipped demonstrations, or those of `domain`: a directory, actions.json or
    domain.pddl, e.g. refine's output) and a Planner."""
    from batchlfd.learn.domain import build_domain, load_actions, read_domain, schemas_from_domain
    from batchlfd.pipeline import learn_from_files
    from batchlfd.plan.planner import Planner
    from batchlfd.scenario import load_scenario, with_robot

    scenario = with_robot(load_scenario("thesis"), robot)
    if domain is not None:
        path = Path(domain)
        path = path / "actions.json" if path.is_dir() else path
        schemas = load_actions(path) if path.suffix == ".json" else schemas_from_domain(read_domain(path))
        return scenario, schemas, Planner(build_domain(list(schemas)), scenario.cube_names, planner_name)
    demos = sorted(
        Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-*.jsonl")
    )
    schemas = learn_from_files(demos)[0].schemas
    return scenario, schemas, Planner(build_domain(schemas), scenario.cube_names, planner_name)


def preset_spec(scenario, preset: str):
    """The `PerturbationSpec` of a scenario preset, or of none (`preset == "none"`)."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec

    if preset == "none":
        return PerturbationSpec()
    if preset in scenario.perturbation_presets:
        return PerturbationSpec.parse(scenario.perturbation_presets[preset])
    known = ", ".join(dict.fromkeys(["none", *scenario.perturbation_presets]))
    raise ValueError(f"unknown perturbation preset {preset!r}; known: {known}")


def env_overrides(name: str = "SETS") -> dict:
    """`sim_overrides` of the environment variable `name` ("name=value,..."), for the
    benchmark scripts."""
    import os

    return sim_overrides([kv for kv in os.environ.get(name, "").split(",") if kv])


def sim_overrides(items: list[str]) -> dict:
    """`SimConfig` field overrides from `name=value` items (e.g. noslip_iterations=0), each
    value converted to the field's type."""
    from dataclasses import fields

    from batchlfd.execute.sim.worlds import SimConfig

    types = {f.name: type(getattr(SimConfig(), f.name)) for f in fields(SimConfig)}
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        settable = name in types and types[name] in (int, float, bool)
        if not settable or name in ("dt_s", "substeps", "cuda_graph") or not value:
            raise ValueError(f"--set {item!r}: expected name=value for a numeric SimConfig field "
                "(not dt_s, substeps or cuda_graph, which have their own options)")
        kind = types[name]
        try:
            if kind is bool:
                out[name] = {"1": True, "true": True, "0": False, "false": False}[value.lower()]
            else:
                out[name] = kind(value)
        except (KeyError, ValueError):
            raise ValueError(f"--set {item!r}: {value!r} is not a {kind.__name__}") from None
    return out
