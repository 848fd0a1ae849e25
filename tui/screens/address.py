"""Where to listen for a live stream: a small modal with one input field, prefilled."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Static


class AddressScreen(ModalScreen[str | None]):
    """Dismissed with the ``HOST:PORT`` entered (enter), or None (escape)."""

    DEFAULT_CSS = """
    AddressScreen { align: center middle; }
    #address-box { width: 64; height: auto; border: thick $primary; background: $surface;
                   padding: 0 1; }
    #address-hint { color: $text-muted; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, address: str) -> None:
        super().__init__()
        self.address = address

    def compose(self) -> ComposeResult:
        with Vertical(id="address-box"):
            yield Static("listen for a live stream on HOST:PORT", classes="heading")
            yield Input(value=self.address, placeholder="127.0.0.1:7777", id="address-input")
            yield Static(
                "port 0: any free port (shown); 0.0.0.0:PORT takes a headset on the network. "
                "The client sends the recording format, header first (docs/streaming.md).",
                id="address-hint",
                markup=False,
            )

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.dismiss(event.value.strip())

    def action_cancel(self) -> None:
        self.dismiss(None)
