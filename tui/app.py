"""The batchlfd terminal UI: one tab per screen over a Session computed before start-up.

``make_app`` analyses the demonstrations and learns from them before Textual owns the
terminal (Warp prints to stderr when it initialises); the CLI runs ``make_app(...).run()``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

from platformdirs import user_downloads_path
from textual import events
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.widgets import Footer, Static, TabbedContent, TabPane

from batchlfd.tui.commands import BatchlfdCommands
from batchlfd.tui.messages import JumpToFrames, Relearned, SceneGoal
from batchlfd.tui.replays import ReplayError, load_replay
from batchlfd.tui.screens.actions import ActionsPane
from batchlfd.tui.screens.demo import DemoPane
from batchlfd.tui.screens.domain import DomainPane
from batchlfd.tui.screens.help import HelpScreen
from batchlfd.tui.screens.plan import PlanPane
from batchlfd.tui.screens.record import RecordPane
from batchlfd.tui.screens.replay import ReplayScreen
from batchlfd.tui.screens.rollouts import RolloutsPane
from batchlfd.tui.session import Session, load_session

# The smallest terminal the screens are laid out for (columns, rows); below it the app says so
# instead of drawing them (a table squeezed to a few columns is not a table).
MIN_SIZE = (60, 18)

PANES = {
    "demo": DemoPane,
    "actions": ActionsPane,
    "domain": DomainPane,
    "plan": PlanPane,
    "rollouts": RolloutsPane,
    "record": RecordPane,
}


class BatchlfdApp(App):
    TITLE = "batchlfd"
    CSS_PATH = "app.tcss"
    COMMANDS = App.COMMANDS | {BatchlfdCommands}
    TABS = (
        ("demo", "Demonstration"),
        ("actions", "Learned actions"),
        ("domain", "Domain & problem"),
        ("plan", "Plan"),
        ("rollouts", "Rollouts"),
        ("record", "Record"),
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("question_mark", "help", "Help", key_display="?"),
        Binding("1", "open_tab('demo')", "Demo", show=False),
        Binding("2", "open_tab('actions')", "Actions", show=False),
        Binding("3", "open_tab('domain')", "Domain", show=False),
        Binding("4", "open_tab('plan')", "Plan", show=False),
        Binding("5", "open_tab('rollouts')", "Rollouts", show=False),
        Binding("6", "open_tab('record')", "Record", show=False),
        Binding("ctrl+q", "quit", "Quit"),
    ]

    def __init__(
        self, session: Session, results: str | None = None, record_dir: str | Path | None = None,
        planner_times: str | Path | None = None, replay: str | Path | None = None,
    ) -> None:  # fmt: skip
        super().__init__()
        self.replay = replay  # a pose replay shown over the tabs at start-up
        self.session = session
        self.results = results
        self.record_dir = record_dir
        self.planner_times = planner_times
        self.set_sub_title()

    def set_sub_title(self) -> None:
        s = self.session
        self.sub_title = (
            f"scenario {s.scenario.name}, robot {robot_name(s.scenario)}, {len(s.analyses)} demos, "
            f"planner {s.planner}"
        )

    def compose(self) -> ComposeResult:
        yield Static(id="too-small")
        with TabbedContent(id="tabs"):
            for tab, title in self.TABS:
                with TabPane(title, id=f"tab-{tab}"):
                    if tab == "rollouts":
                        yield RolloutsPane(self.results, self.session, id=tab)
                    elif tab == "plan":
                        yield PlanPane(self.session, self.planner_times, id=tab)
                    elif tab == "record":
                        yield RecordPane(self.session, self.record_dir, id=tab)
                    else:
                        yield PANES[tab](self.session, id=tab)
        yield Footer()

    def on_resize(self, event: events.Resize) -> None:
        small = event.size.width < MIN_SIZE[0] or event.size.height < MIN_SIZE[1]
        self.screen.set_class(small, "-too-small")
        if small:
            self.query_one("#too-small", Static).update(
                f"The terminal is {event.size.width}x{event.size.height}; batchlfd needs at "
                f"least {MIN_SIZE[0]}x{MIN_SIZE[1]}. Make it larger, or ctrl+q to quit."
            )

    def on_mount(self) -> None:
        self.focus_pane("demo")
        if self.replay is not None:
            self.open_replay(self.replay)

    def open_replay(self, path: str | Path) -> bool:
        """The replay view of a pose replay file; a missing or malformed one is notified."""
        try:
            replay = load_replay(path)
        except ReplayError as exc:
            self.notify(str(exc), severity="error", title="replay")
            return False
        self.push_screen(ReplayScreen(replay, self.session.scenario))
        return True

    async def action_quit(self) -> None:
        """Quit at once; a batch under way is stopped (its process ends) and says so."""
        rollouts = self.pane("rollouts")
        if rollouts.batch_running:
            self.notify("stopping the batch ...", title="batch")
            rollouts.batch_abandon.set()
        await super().action_quit()

    def on_unmount(self) -> None:
        self.session.close()  # the planner worker process, a plan under way in it included

    def focus_pane(self, tab: str) -> None:
        pane = self.pane(tab)
        if hasattr(pane, "focus_default"):
            pane.focus_default()
        else:
            pane.focus()

    def pane(self, tab: str):
        return self.query_one(f"#{tab}", PANES[tab])

    def action_open_tab(self, tab: str) -> None:
        self.query_one(TabbedContent).active = f"tab-{tab}"
        self.focus_pane(tab)

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        tab = event.pane.id.removeprefix("tab-") if event.pane.id else ""
        if tab in PANES:
            self.focus_pane(tab)

    def action_plan_goal(self, goal: str) -> None:
        self.action_open_tab("plan")
        self.pane("plan").action_plan(goal)

    def action_demo_go_to(self) -> None:
        self.action_open_tab("demo")
        self.pane("demo").action_go_to()

    def action_demo_play(self) -> None:
        self.action_open_tab("demo")
        self.pane("demo").action_play()

    def action_rollouts_chart(self) -> None:
        self.action_open_tab("rollouts")
        self.pane("rollouts").action_chart()

    def action_rollouts_new_batch(self) -> None:
        self.action_open_tab("rollouts")
        self.pane("rollouts").action_new_batch()

    def action_plan_times(self) -> None:
        self.action_open_tab("plan")
        self.pane("plan").action_times()

    def action_help(self) -> None:
        sections = {
            "everywhere": [b for b in self.BINDINGS if b.description],
            **{title: list(PANES[tab].BINDINGS) for tab, title in self.TABS},
            "Replay": list(ReplayScreen.BINDINGS),
        }
        self.push_screen(HelpScreen(sections))

    def notify(self, message: str, *, title: str = "", severity="information",
               timeout: float | None = None, markup: bool = False) -> None:  # fmt: skip
        """Notifications show file names, cube and goal names as they are: no markup."""
        if title == "Screenshot" and "[$text-success]" in message:
            return  # Textual's own toast, in markup: _on_delivery_complete says it plainly
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=markup)

    def _on_delivery_complete(self, event: events.DeliveryComplete) -> None:
        """A saved screenshot, said in plain text (Textual's own toast carries markup that
        our plain notifications would show as it is)."""
        if event.name == "screenshot":
            where = f" to {event.path}" if event.path is not None else ""
            self.notify(f"Saved screenshot{where}", title="Screenshot")

    def deliver_screenshot(self, filename=None, path=None, time_format=None):
        """Screenshots go to the user's Downloads folder where there is one, else into the
        working directory (Textual would fail on a missing Downloads folder)."""
        if path is None:
            downloads = user_downloads_path()
            path = str(downloads) if downloads.is_dir() else os.getcwd()
        return super().deliver_screenshot(filename, path, time_format)

    def on_relearned(self, message: Relearned) -> None:
        """Saved recordings joined the session: every screen takes the new session (the
        Demonstration screen shows the newest recording, the Plan screen plans again)."""
        if message.session is not None:
            old, self.session = self.session, message.session
            newest = self.session.analyses[-1].demo.name
            self.pane("demo").set_session(self.session, show=newest)
            for tab in ("actions", "domain", "plan", "rollouts", "record"):
                self.pane(tab).set_session(self.session)
            self.set_sub_title()
            old.close()  # its planner worker; the new session starts its own
        self.pane("record").show_learned(message)

    def on_scene_goal(self, message: SceneGoal) -> None:
        """A scene became a goal: every screen takes the session with it; the Plan screen
        plans it."""
        old, self.session = self.session, self.session.with_goal(message.name, message.arrangement)
        for tab in ("actions", "domain", "plan", "rollouts", "record"):
            self.pane(tab).set_session(self.session)
        old.close()  # its planner worker; the new session starts its own
        self.notify(f"the arrangement is goal {message.name!r}", title="goal")
        self.action_plan_goal(message.name)

    def on_jump_to_frames(self, message: JumpToFrames) -> None:
        if self.pane("demo").show_frames(message.demo, message.frame):
            self.action_open_tab("demo")
        else:
            self.notify(f"demonstration {message.demo!r} is not loaded", severity="warning")


def robot_name(scenario) -> str:
    """The scenario's robot as its table names it (the description itself if unreadable)."""
    from batchlfd.errors import RobotError
    from batchlfd.robots import load_robot

    try:
        return load_robot(scenario.robot.description).name
    except RobotError:
        return scenario.robot.description


def make_app(
    scenario: str = "thesis",
    demos: Sequence[str | Path] | None = None,
    domain: str | Path | None = None,
    results: str | Path | None = None,
    planner: str = "pyperplan",
    record_dir: str | Path | None = None,
    planner_times: str | Path | None = None,
    replay: str | Path | None = None,
    request: str | None = None,
    robot: str | None = None,
) -> BatchlfdApp:
    """Load and learn everything (the slow part, before the UI starts) and build the app.
    ``demos``: exactly these recordings (None: the shipped ones); ``record_dir``: where the
    Record screen saves (None: ``recordings/`` under the working directory, made at the first
    save); ``planner_times``: a ``batchlfd bench planner`` JSON, shown as Fig. 7 on the Plan
    screen (None: the screen offers to open one, key t); ``replay``: a pose replay file
    (``batchlfd stats`` with replays), opened in the replay view over the tabs; ``request``:
    a request of the scenario (``refine``'s requests.toml) whose scene both sides start from;
    ``robot``: the robot the UI's batches run instead of the scenario's."""
    session = load_session(scenario, demos, domain, planner, request, robot)
    path = str(results) if results is not None else None
    return BatchlfdApp(session, path, record_dir, planner_times, replay=replay)
