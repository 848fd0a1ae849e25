"""Command palette: open a screen, plan a goal."""

from __future__ import annotations

from functools import partial

from textual.command import Hit, Hits, Provider


class BatchlfdCommands(Provider):
    def commands(self) -> list[tuple[str, object, str]]:
        app = self.app
        out = [
            (f"Open {title}", partial(app.action_open_tab, tab), f"show the {title} screen")
            for tab, title in app.TABS
        ]
        out += [
            (
                f"Plan {goal}",
                partial(app.action_plan_goal, goal),
                f"plan {goal} with {app.session.planner}",
            )
            for goal in app.session.goals
        ]
        return out

    async def discover(self) -> Hits:
        for name, callback, help_text in self.commands():
            yield Hit(1.0, name, callback, help=help_text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for name, callback, help_text in self.commands():
            score = matcher.match(name)
            if score > 0:
                yield Hit(score, matcher.highlight(name), callback, help=help_text)
