"""Plain-language text for literals and states, shared by the CLI and the TUI."""

from __future__ import annotations

from batchlfd.symbols import plain_text

NOISE = "observation_noise"


def literal_text(lit: tuple[str, tuple[str, ...], bool]) -> str:
    pred, args, value = lit
    atom = f"{pred}({', '.join(args)})"
    return atom if value else f"not {atom}"


def literal_words(lit: tuple[str, tuple[str, ...], bool]) -> str:
    pred, args, value = lit
    return plain_text((pred, tuple(a.lstrip("?") for a in args)), value)


def event_line(ev: dict) -> str:
    """One line of a world's event log (see :class:`batchlfd.execute.execution.WorldLog`)."""
    kind = ev["kind"]
    if kind == "plan":
        plan = " ".join(ev["plan"]) or "-"
        cached = " (cached)" if ev.get("cached") else ""
        return f"plan  {ev['status']}{cached}: {plan} {ev.get('reason') or ''}".rstrip()
    if kind == "check":
        mark = "ok" if ev["ok"] else "FAILED " + "; ".join(ev.get("failed", []))
        return f"check {ev['check']:<4} {ev['action']}: {mark}"
    if kind == "action":
        status = ev.get("status", "")
        steps = f" [{ev['steps']} steps]" if "steps" in ev else ""
        skill = f" (skill {status})" if status not in ("", "done") else ""
        return f"act   {ev['action']}{skill}{steps}"
    if kind == "perturbation":
        return f"!!    {perturbation_text(ev)}"
    if kind == "stop":
        seen = f" (seen: {'; '.join(ev['seen'])})" if ev.get("seen") else ""
        unmet = f"; goal not met: {', '.join(ev['goal_unmet'])}" if ev.get("goal_unmet") else ""
        return f"stop  {ev['outcome']} {ev.get('reason', '')}".rstrip() + seen + unmet
    return str(ev)


def literal_compact(lit: tuple[str, tuple[str, ...], bool]) -> str:
    """Short form for narrow tables: ``¬above(x,y)`` for ``not is_above(?x, ?y)``."""
    pred, args, value = lit
    name = pred.removeprefix("is_")
    shown = [a.lstrip("?") for a in args if a not in ("table", "gripper")]
    call = f"({','.join(shown)})" if shown else ""
    return f"{'' if value else '¬'}{name}{call}"


def _number(v) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _where(p) -> str:
    xs = [_number(v) for v in p] if isinstance(p, list) else []
    if not xs or None in xs:
        return "?"
    return "(" + ", ".join(f"{v:.2f}" for v in xs) + ")"


def perturbation_text(ev: dict) -> str:
    """One perturbation event in words (fields as in docs/results.md; any missing or of
    the wrong type is left out, not an error)."""
    kind = str(ev.get("perturbation", "?"))
    t = _number(ev.get("t_s"))
    at = f" at {t:.1f} s" if t is not None else ""
    cube = str(ev.get("cube", "?"))
    size_m = _number(ev.get("magnitude_m"))
    if kind == NOISE:
        wrong = ev.get("wrong") if isinstance(ev.get("wrong"), list) else []
        mm = f" ({size_m * 1e3:.0f} mm)" if size_m is not None else ""
        return f"observation noise{at}{mm}: saw {', '.join(str(w) for w in wrong[:3])}"
    if kind in ("displace", "out_of_reach"):
        what = "displaced" if kind == "displace" else "pushed out of reach"
        return f"{cube} {what}{at}: {_where(ev.get('from'))} -> {_where(ev.get('to'))}"
    during = f" during {ev['action']}" if isinstance(ev.get("action"), str) else ""
    size = f" of {size_m * 1e3:.0f} mm" if kind == "placement_error" and size_m is not None else ""
    went = f": {cube} ended at {_where(ev['to'])}" if "to" in ev else ""
    return f"{kind.replace('_', ' ')}{size}{during}{at}{went}"
