"""Learned action schemas as a unified-planning domain, written and read as PDDL.

No PDDL text is formatted here: the domain goes through ``PDDLWriter``, and a domain file
is read back with ``PDDLReader``. ``actions.json`` keeps what PDDL cannot: support counts and
the episodes each action came from.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from unified_planning.io import PDDLReader, PDDLWriter
from unified_planning.shortcuts import (
    BoolType,
    Fluent,
    InstantaneousAction,
    Not,
    Object,
    Problem,
    UserType,
    get_environment,
)

from batchlfd.errors import DomainError
from batchlfd.files import atomic_write_text, read_json_file, refuse_special
from batchlfd.learn.schema import ORIGINS, ActionSchema, LiteralSupport, SourceEpisode
from batchlfd.scene import GRIPPER, TABLE
from batchlfd.symbols import PREDICATES

get_environment().credits_stream = None  # credits would print into the TUI and JSON output

TYPE_NAMES = ("cube", "surface", "hand")  # object names table and gripper are constants


def param_names(signature: tuple[str, ...], types: dict) -> dict:
    """Readable PDDL parameter names: ?c ?d for cubes, ?s for a surface, ?h for a hand."""
    cube_names = iter(("c", "d"))
    return {(next(cube_names) if t == "cube" else t[0]): types[t] for t in signature}


class Vocabulary:
    """The UP types, fluents and constant objects shared by domains and problems."""

    def __init__(self) -> None:
        self.types = {t: UserType(t) for t in TYPE_NAMES}
        self.fluents = {
            name: Fluent(name, BoolType(), **param_names(sig, self.types))
            for name, sig in PREDICATES.items()
        }
        self.constants = {
            TABLE: Object(TABLE, self.types["surface"]),
            GRIPPER: Object(GRIPPER, self.types["hand"]),
        }


def to_up_action(schema: ActionSchema, vocab: Vocabulary) -> InstantaneousAction:
    action = InstantaneousAction(
        schema.name, **{p[1:]: vocab.types[t] for p, t in schema.parameters}
    )
    params = {f"?{p.name}": p for p in action.parameters}

    def arg(a: str):
        return params[a] if a.startswith("?") else vocab.constants[a]

    for pred, args, value in sorted(schema.preconditions):
        f = vocab.fluents[pred](*(arg(a) for a in args))
        action.add_precondition(f if value else Not(f))
    # Deletes are written before adds; PDDL semantics apply deletes first either way.
    for pred, args, value in sorted(schema.effects, key=lambda lit: (lit[2], lit[0], lit[1])):
        action.add_effect(vocab.fluents[pred](*(arg(a) for a in args)), value)
    return action


def build_domain(
    schemas: list[ActionSchema] | tuple[ActionSchema, ...], name: str = "batchlfd"
) -> Problem:
    """A UP problem holding the domain: types, fluents, constants and the learned actions."""
    vocab = Vocabulary()
    problem = Problem(name)
    for f in vocab.fluents.values():
        problem.add_fluent(f, default_initial_value=False)
    problem.add_objects(vocab.constants.values())
    for sc in schemas:
        problem.add_action(to_up_action(sc, vocab))
    return problem


def domain_text(problem: Problem) -> str:
    return PDDLWriter(problem).get_domain()


def domain_digest(problem: Problem) -> str:
    return hashlib.sha256(domain_text(problem).encode()).hexdigest()[:16]


def write_domain(schemas, out_dir: str | Path, name: str = "batchlfd") -> tuple[Path, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    problem = build_domain(schemas, name)
    domain_path = out / "domain.pddl"
    atomic_write_text(domain_path, PDDLWriter(problem).get_domain())
    actions_path = out / "actions.json"
    atomic_write_text(
        actions_path, json.dumps({"actions": [schema_to_json(s) for s in schemas]}, indent=2) + "\n"
    )
    return domain_path, actions_path


def schema_to_json(s: ActionSchema) -> dict:
    """An action as ``actions.json`` holds it; each literal with the episodes that showed it,
    by origin (``"support": {"demonstration": 7, "practice": 0}``) where that is known."""
    known = {(ls.kind, ls.literal): ls for ls in s.literal_support}

    def lits(ls, kind):
        out = []
        for p, a, v in sorted(ls):
            entry = {"predicate": p, "args": list(a), "value": v}
            sup = known.get((kind, (p, a, v)))
            if sup is not None:
                entry["support"] = {"demonstration": sup.demonstration, "practice": sup.practice}
            out.append(entry)
        return out

    return {
        "name": s.name,
        "skill": s.skill,
        "parameters": [{"name": p, "type": t} for p, t in s.parameters],
        "preconditions": lits(s.preconditions, "precondition"),
        "effects": lits(s.effects, "effect"),
        "support": s.support,
        "support_by_origin": s.support_by_origin(),
        "episodes": [
            {
                "demo": e.demo,
                "index": e.index,
                "skill": e.skill,
                "start_frame": e.start_frame,
                "end_frame": e.end_frame,
                "objects": list(e.objects),
                "origin": e.origin,
            }
            for e in s.sources
        ],
    }


def check_schema(s: ActionSchema) -> None:
    """That a schema speaks batchlfd's vocabulary: known predicates with their arity, typed
    parameters of our types, arguments that are parameters or the constants table and gripper
    of the right type. Raises DomainError naming the action and the literal."""
    kinds = dict(s.parameters)
    for p, t in s.parameters:
        if t not in TYPE_NAMES:
            raise DomainError(f"action {s.name}: parameter {p} has unknown type {t!r} "
                              f"(known: {', '.join(TYPE_NAMES)})")  # fmt: skip
    constants = {TABLE: "surface", GRIPPER: "hand"}
    for kind, lits in (("precondition", s.preconditions), ("effect", s.effects)):
        for pred, args, value in sorted(lits):
            text = f"{kind} {pred}({', '.join(args)})"
            if not isinstance(value, bool):
                raise DomainError(f"action {s.name}: {text}: value must be true or false")
            if pred not in PREDICATES:
                raise DomainError(f"action {s.name}: {text}: unknown predicate "
                                  f"(known: {', '.join(PREDICATES)})")  # fmt: skip
            sig = PREDICATES[pred]
            if len(args) != len(sig):
                raise DomainError(f"action {s.name}: {text}: takes {len(sig)} arguments")
            for a, t in zip(args, sig, strict=True):
                got = kinds.get(a, constants.get(a))
                if got is None:
                    raise DomainError(f"action {s.name}: {text}: {a!r} is neither a parameter "
                                      "nor table or gripper")  # fmt: skip
                if got != t:
                    raise DomainError(f"action {s.name}: {text}: {a} is a {got}, expected a {t}")


def schema_from_json(d: dict) -> ActionSchema:
    support: list[LiteralSupport] = []

    def lits(ls, kind):
        out = set()
        for x in ls:
            if not isinstance(x["value"], bool) or not isinstance(x["args"], list):
                raise TypeError(f"literal {x!r}: args must be a list, value true or false")
            lit = (str(x["predicate"]), tuple(str(a) for a in x["args"]), x["value"])
            out.add(lit)
            if "support" in x:
                by = x["support"]
                counts = [by.get(o, 0) for o in ORIGINS]
                if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in counts):
                    raise TypeError(f"literal {x!r}: support counts must be whole numbers")
                support.append(LiteralSupport(kind, lit, *counts))
        return frozenset(out)

    return ActionSchema(
        name=d["name"],
        skill=d["skill"],
        parameters=tuple((p["name"], p["type"]) for p in d["parameters"]),
        preconditions=lits(d["preconditions"], "precondition"),
        effects=lits(d["effects"], "effect"),
        support=int(d["support"]),
        sources=tuple(
            SourceEpisode(
                e["demo"],
                e["index"],
                e["skill"],
                e["start_frame"],
                e["end_frame"],
                tuple(e["objects"]),
                _origin(e.get("origin", "demonstration")),
            )
            for e in d["episodes"]
        ),
        literal_support=tuple(support),
    )


def _origin(value) -> str:
    if value not in ORIGINS:
        raise ValueError(f"episode origin {value!r} is not one of {', '.join(ORIGINS)}")
    return value


def load_actions(path: str | Path) -> list[ActionSchema]:
    path = Path(path)
    data = read_json_file(path, DomainError, "an actions file")
    try:
        schemas = [schema_from_json(d) for d in data["actions"]]
    except RecursionError:
        raise DomainError(f"{path}: nested too deeply to be an actions file") from None
    except (ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
        what = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc).splitlines()[0][:200]
        raise DomainError(f"{path}: not a batchlfd actions file ({what})") from None
    if not schemas:
        raise DomainError(f"{path}: the actions file has no actions")
    for sc in schemas:
        try:
            check_schema(sc)
        except DomainError as exc:
            raise DomainError(f"{path}: {exc}") from None
    return schemas


def read_domain(path: str | Path) -> Problem:
    """Parse a PDDL domain with unified-planning and check it speaks our vocabulary."""
    path = Path(path)
    refuse_special(path, DomainError)
    if not path.is_file():
        raise DomainError(f"{path}: no such domain file")
    try:
        path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DomainError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise DomainError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        problem = PDDLReader().parse_problem(str(path))
    except Exception as exc:  # the PDDL grammar raises several unrelated exception types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DomainError(f"{path}: not a readable PDDL domain ({first})") from None
    for f in problem.fluents:
        sig = tuple(p.type.name if p.type.is_user_type() else str(p.type) for p in f.signature)
        if f.name not in PREDICATES or sig != PREDICATES[f.name]:
            raise DomainError(
                f"{path}: predicate {f.name}({', '.join(sig)}) is not one of batchlfd's "
                f"({', '.join(f'{n}({chr(44).join(t)})' for n, t in PREDICATES.items())})"
            )
    unknown = [t.name for t in problem.user_types if t.name not in TYPE_NAMES]
    if unknown:
        raise DomainError(f"{path}: type {unknown[0]!r} is not one of batchlfd's "
                          f"({', '.join(TYPE_NAMES)})")  # fmt: skip
    if not problem.actions:
        raise DomainError(f"{path}: the domain has no actions")
    # One naming rule: PDDLWriter writes a problem named N as "(domain N-domain)", so a domain
    # read back is named without the suffix; written again, it keeps its name (it grew by
    # "-domain" each time), and problems built from it name it as it is written.
    if problem.name.endswith("-domain"):
        problem.name = problem.name[: -len("-domain")]
    # Make sure every batchlfd fluent exists so problems can state any observed atom.
    types = {t.name: t for t in problem.user_types}
    for t in TYPE_NAMES:
        if t not in types:
            ut = UserType(t)
            types[t] = ut
    for name, sig in PREDICATES.items():
        if not problem.has_fluent(name):
            problem.add_fluent(
                Fluent(name, BoolType(), **param_names(sig, types)),
                default_initial_value=False,
            )
    for const, t in ((TABLE, "surface"), (GRIPPER, "hand")):
        if not problem.has_object(const):
            problem.add_object(Object(const, types[t]))
    return problem


def schemas_from_domain(problem: Problem) -> list[ActionSchema]:
    """Action schemas (for the monitor's checks) from a UP domain, e.g. one read from PDDL.

    Only conjunctions of (possibly negated) atoms and unconditional effects are supported,
    which is what batchlfd writes."""
    out = []
    for action in problem.actions:
        params = tuple((f"?{p.name}", p.type.name) for p in action.parameters)

        def lit(node, positive: bool = True, action=action):
            if node.is_not():
                return lit(node.arg(0), not positive)
            if not node.is_fluent_exp():
                raise DomainError(f"action {action.name}: unsupported condition {node}")
            args = tuple(
                f"?{a.parameter().name}" if a.is_parameter_exp() else str(a.object())
                for a in node.args
            )
            return (node.fluent().name, args, positive)

        pre = []
        for cond in action.preconditions:
            parts = cond.args if cond.is_and() else [cond]
            pre += [lit(c) for c in parts]
        effs = []
        for e in action.effects:
            if e.is_conditional():
                raise DomainError(f"action {action.name}: conditional effects are not supported")
            name, args, _ = lit(e.fluent)
            effs.append((name, args, e.value.is_true()))
        skill = next(
            (s for s in ("unstack", "release", "stack", "pick") if action.name.startswith(s)),
            action.name,
        )
        out.append(ActionSchema(action.name, skill, params, frozenset(pre), frozenset(effs), 0, ()))
    return out
