"""Command palette: open a screen, plan a goal, go to a frame or time, switch the Rollouts
chart, start a batch, show Fig. 7."""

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
        out += [
            ("Go to a frame or time", app.action_demo_go_to,
             "on the Demonstration screen: frame 630, or 7.0 s"),
            ("Play/pause the demonstration", app.action_demo_play,
             "at the recording's own speed"),
            ("Rollouts: Fig. 6 or table", app.action_rollouts_chart,
             "success per goal and mode with Wilson intervals, or the table of numbers"),
            ("Rollouts: start a batch", app.action_rollouts_new_batch,
             "goals, worlds, perturbations, seed, device, planner; runs here"),
            ("Plan: Fig. 7 planner times", app.action_plan_times,
             "planning time against domain size, from a bench planner JSON"),
        ]  # fmt: skip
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
