"""How many actions, with which literals? Merging lifted episodes by support.

Episodes come from demonstrations (a person, tracked: noisy) and from practice (the robot's
own trials in the batch simulator, observed without noise; :mod:`batchlfd.learn.practice`).
The rules, per skill:

* Episodes are grouped by their effects (up to parameter renaming). The group with the most
  demonstrated episodes is the skill's action.
* Another group is an action of its own (``pick_2``) when the demonstrations really differ
  (its effects are seen in at least ``VARIANT_MIN`` demonstrated episodes and
  ``VARIANT_SHARE`` of the skill's), when a demonstration acted on other cubes than the
  action does (another parameter count: the moved cube left or reached contact with a cube),
  or when practice shows it in at least ``PracticeSettings.min_successes`` trials.
  A smaller demonstrated group is noise and joins the action; a smaller practised one is
  left out, and a warning says how many trials it had.
* Within an action, a literal is kept when it holds in more than ``quorum`` of the
  demonstrated episodes (with one or two: in all of them), and practice does not drop it:
  a practised-only action keeps what held in every trial; where practice and demonstrations
  meet, a demonstrated literal goes only when ``min_successes`` successful trials went
  without it. So practice widens the demonstrated actions, it never narrows them.
* Identical actions up to renaming are one action.

Every action keeps its support and source episodes, and every literal how many episodes of
each origin showed it (:class:`~batchlfd.learn.schema.LiteralSupport`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from batchlfd.config import DEFAULT_PRACTICE, PracticeSettings
from batchlfd.learn.schema import ActionSchema, Literal, LiteralSupport

QUORUM = 0.5
VARIANT_SHARE = 0.25
VARIANT_MIN = 2
SKILL_ORDER = ("pick", "release", "stack", "unstack")


def merge(
    schemas: Sequence[ActionSchema],
    quorum: float = QUORUM,
    practice: PracticeSettings = DEFAULT_PRACTICE,
) -> tuple[list[ActionSchema], list[str]]:
    """Merge lifted episodes (one source each, or already merged ones) into actions; returns
    (actions, warnings). See the module docstring for the rules."""
    warnings: list[str] = []
    by_skill: dict[str, dict[tuple, list[ActionSchema]]] = {}
    for sc in schemas:
        eff_key = ActionSchema(
            sc.name, sc.skill, sc.parameters, frozenset(), sc.effects, 1, ()
        ).canonical()
        by_skill.setdefault(sc.skill, {}).setdefault(eff_key, []).append(sc)
    order = {s: i for i, s in enumerate(SKILL_ORDER)}
    out: list[ActionSchema] = []
    for skill in sorted(by_skill, key=lambda s: (order.get(s, len(order)), s)):
        for k, group in enumerate(_actions_of(skill, list(by_skill[skill].values()), practice,
                                              warnings)):  # fmt: skip
            name = skill if k == 0 else f"{skill}_{k + 1}"
            out.append(_merged(name, skill, group, quorum, practice, warnings))
    return _deduplicated(out, warnings), warnings


def _demos(group: Sequence[ActionSchema]) -> int:
    return sum(sc.support_by_origin()["demonstration"] for sc in group)


def _trials(group: Sequence[ActionSchema]) -> int:
    return sum(sc.support_by_origin()["practice"] for sc in group)


def _actions_of(
    skill: str, groups: list[list[ActionSchema]], practice: PracticeSettings, warnings: list[str]
) -> list[list[ActionSchema]]:
    """The episode groups of one skill that are actions, the skill's own first."""
    groups.sort(key=lambda g: (-_demos(g), -len(g)))
    main, rest = groups[0], groups[1:]
    total = sum(_demos(g) for g in groups)
    arity = len(main[0].parameters)
    real, noise = [], []
    for g in rest:
        d, p = _demos(g), _trials(g)
        differ = d >= max(VARIANT_MIN, VARIANT_SHARE * total)
        other_cubes = d and len(g[0].parameters) != arity  # a structural variant
        practised = not d and p >= practice.min_successes
        if differ or other_cubes or practised:
            real.append(g)
        elif d:
            noise += g
        else:
            warnings.append(
                f"{skill}: a practised variant ({_effects_text(g[0])}) had {p} successful "
                f"trials, fewer than the {practice.min_successes} it needs; left out"
            )
    if any(_demos(g) >= max(VARIANT_MIN, VARIANT_SHARE * total) for g in real):
        sizes = ", ".join(str(_demos(g)) for g in [main, *real] if _demos(g))
        warnings.append(f"{skill}: demonstrations disagree on the effects (support {sizes}); "
                        "kept as separate actions")  # fmt: skip
    return [main + noise, *real]


def _effects_text(sc: ActionSchema) -> str:
    return ", ".join(f"{'' if v else 'not '}{p}({', '.join(a)})" for p, a, v in sorted(sc.effects))


def _merged(
    name: str,
    skill: str,
    group: Sequence[ActionSchema],
    quorum: float,
    practice: PracticeSettings,
    warnings: list[str],
) -> ActionSchema:
    pre, pre_support = _kept(name, "precondition", group, lambda sc: sc.preconditions, quorum,
                             practice, warnings)  # fmt: skip
    eff, eff_support = _kept(name, "effect", group, lambda sc: sc.effects, quorum, practice,
                             warnings)  # fmt: skip
    return ActionSchema(
        name=name,
        skill=skill,
        parameters=group[0].parameters,
        preconditions=pre,
        effects=eff,
        support=sum(g.support for g in group),
        sources=tuple(src for g in group for src in g.sources),
        literal_support=(*pre_support, *eff_support),
    )


def _kept(
    name: str,
    kind: str,
    group: Sequence[ActionSchema],
    literals: Callable[[ActionSchema], frozenset[Literal]],
    quorum: float,
    practice: PracticeSettings,
    warnings: list[str],
) -> tuple[frozenset[Literal], list[LiteralSupport]]:
    """The literals of ``kind`` the group keeps (module docstring), with their support; a
    warning for each literal some but not all demonstrated episodes have, and for each
    demonstrated literal practice dropped."""
    demo: dict[Literal, list[ActionSchema]] = {}
    tried: dict[Literal, int] = {}
    for sc in group:
        by = sc.support_by_origin()
        for lit in literals(sc):
            if by["demonstration"]:
                demo.setdefault(lit, []).append(sc)
            tried[lit] = tried.get(lit, 0) + by["practice"]
    d = _demos(group)
    p = _trials(group)
    need = d if d <= 2 else math.floor(quorum * d) + 1
    kept: set[Literal] = set()
    for lit in sorted(set(demo) | set(tried)):
        shown = sum(_demos([sc]) for sc in demo.get(lit, []))
        by_demos = shown >= need if d else tried.get(lit, 0) == p
        without = p - tried.get(lit, 0)
        if by_demos and d and p and without >= practice.min_successes:
            warnings.append(f"{name}: {kind} {_text(lit)} dropped: {without} successful "
                            "practice trials went without it")  # fmt: skip
            continue
        if by_demos:
            kept.add(lit)
    _warn_disagreement(name, kind, group, demo, d, kept, warnings)
    support = [
        LiteralSupport(kind, lit, sum(_demos([sc]) for sc in demo.get(lit, [])), tried.get(lit, 0))
        for lit in sorted(kept)
    ]
    return frozenset(kept), support


def _warn_disagreement(name, kind, group, demo, d, kept, warnings) -> None:
    """A warning for each literal that holds in some but not all demonstrated episodes."""
    demonstrated = [sc for sc in group if _demos([sc])]
    for lit, having in sorted(demo.items()):
        if sum(_demos([sc]) for sc in having) == d:
            continue
        if lit in kept:
            odd = [sc for sc in demonstrated if not any(sc is h for h in having)]
            verdict = f"kept, holds in {sum(_demos([h]) for h in having)} of {d} episodes; not in"
        else:
            odd = having
            verdict = f"dropped, holds in {sum(_demos([h]) for h in having)} of {d} episodes:"
        warnings.append(f"{name}: {kind} {_text(lit)} {verdict} {_episodes(odd)}")


def _text(lit: Literal) -> str:
    pred, args, value = lit
    return f"{'' if value else 'not '}{pred}({', '.join(args)})"


def _episodes(schemas: Sequence[ActionSchema], limit: int = 6) -> str:
    names = [f"{src.demo} episode {src.index}" for sc in schemas for src in sc.sources]
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def _deduplicated(actions: list[ActionSchema], warnings: list[str]) -> list[ActionSchema]:
    """Identical up to renaming (e.g. two names for one behaviour): keep the first."""
    seen: dict[tuple, int] = {}
    unique: list[ActionSchema] = []
    for sc in actions:
        key = sc.canonical()
        if key in seen:
            i = seen[key]
            old = unique[i]
            unique[i] = ActionSchema(
                old.name, old.skill, old.parameters, old.preconditions, old.effects,
                old.support + sc.support, old.sources + sc.sources, old.literal_support,
            )  # fmt: skip
            warnings.append(f"{sc.name} is identical to {old.name} up to renaming; merged")
        else:
            seen[key] = len(unique)
            unique.append(sc)
    return unique
