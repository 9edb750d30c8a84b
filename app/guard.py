"""A gate in front of viser for what browsers send: only sane control values get through.

A raw websocket client can send any GuiUpdateMessage, bypassing the browser's min/max
and dropdown options. viser 1.1.1 would apply it as is (``setattr`` of ANY property
named in the message, e.g. ``update_cb`` or ``options``), broadcast it to every other
browser, and only then run our callbacks - and not even that for a client that has not
yet sent its first camera message. So the gate runs first, on viser's event loop:

- only ``{"value": v}`` updates (all the browser ever sends) from connected clients;
- numbers must be finite real numbers (no bool, str, NaN, inf), clamped to the slider's
  min/max or the number box's bounds;
- dropdowns accept only one of their options;
- a refused update never reaches viser;
- after each update every browser, the sender included, is sent the value in force:
  viser only syncs the *other* browsers, so a sender that received another browser's
  older value while its own was in flight would go on showing that older value.

The config checks (the same as the CLI's) then run in app.demo's callbacks, which revert
what Config.replace rejects. This relies on viser internals (checked against 1.1.1):
the handler list ``_websock_server._incoming_handlers`` and ``gui._handle_gui_updates``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

log = logging.getLogger("visservo.app")


def check(handle: Any, value: Any) -> tuple[bool, Any, str]:
    """(accepted, value to apply, reason if refused) for a browser's value of handle."""
    impl = handle._impl
    if impl.is_button:
        options = tuple(getattr(handle, "options", ()) or ())  # a button group
        if not options:
            return True, True, ""
        if isinstance(value, str) and value in options:
            return True, value, ""
        return False, None, f"{value!r:.40}: not one of {', '.join(options)}"
    current = impl.value
    label = getattr(handle, "label", "?")
    if isinstance(current, bool):  # a checkbox
        if isinstance(value, bool):
            return True, value, ""
        return False, None, f"{label} = {value!r:.40}: must be true or false"
    if isinstance(current, str):
        options = tuple(getattr(handle, "options", ()) or ())
        if isinstance(value, str) and value in options:
            return True, value, ""
        return False, None, f"{label} = {value!r:.40}: not one of {', '.join(options)}"
    if isinstance(current, (int, float)) and not isinstance(current, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, None, f"{label} = {value!r:.40}: must be a number"
        if not math.isfinite(value):
            return False, None, f"{label} = {value}: must be a finite number"
        lo, hi = getattr(handle, "min", None), getattr(handle, "max", None)
        if lo is not None:
            value = max(value, lo)
        if hi is not None:
            value = min(value, hi)
        return True, type(current)(value), ""
    return False, None, f"{label}: this control takes no input"


def install(server: viser.ViserServer, on_reject: Callable[[str], None]) -> None:
    """Put the gate in front of viser's handler of GuiUpdateMessage."""
    ws = server._websock_server
    handlers = ws._incoming_handlers[_messages.GuiUpdateMessage]
    inner = server.gui._handle_gui_updates
    index = handlers.index(inner)  # bound methods compare equal

    def show_everyone(uuid: str, value: Any) -> None:
        # the same redundancy key as viser's own sync message, so an unsent one is replaced
        ws.queue_message(_messages.GuiUpdateMessage(uuid, {"value": value}))

    async def gate(client_id: int, message: _messages.GuiUpdateMessage) -> None:
        try:
            handle = server.gui._gui_input_handle_from_uuid.get(message.uuid)
            if handle is None or client_id not in server._connected_clients:
                return  # unknown control, or a client that never said hello
            updates = message.updates
            if not isinstance(updates, dict) or set(updates) != {"value"}:
                log.warning("refused GUI update with keys %r", list(updates)[:5]
                            if isinstance(updates, dict) else type(updates).__name__)
                return
            ok, value, reason = check(handle, updates["value"])
            if not ok:
                on_reject(f"rejected: {reason}")
                show_everyone(message.uuid, handle.value)
                return
            message.updates = {"value": value}
        except Exception:  # noqa: BLE001 - a hostile message must not reach viser
            log.exception("refused a malformed GUI update")
            return
        await inner(client_id, message)
        if not handle._impl.is_button:
            show_everyone(message.uuid, handle.value)

    handlers[index] = gate
