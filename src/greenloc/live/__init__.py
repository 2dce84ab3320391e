"""The live service: the adaptive localiser on an MQTT broker (``greenloc serve``) and
a recording played back as the sensors would send it (``greenloc replay``).

It speaks the home stack's conventions through one adapter each
(:mod:`greenloc.live.adapters`: RSS from ESPresense nodes, person events from
Frigate, PIR as Home Assistant binary sensors, door contacts from Zigbee2MQTT);
below them a tracking core (:mod:`greenloc.live.tracking`) knows only access
points and hard and weak oracles; the publishers (:mod:`greenloc.live.publishers`)
send the location with Home Assistant discovery; the switchboard
(:mod:`greenloc.live.actuators`) switches the oracles as their actuators say (Frigate's
detection or camera, a plug), waits for each switch's confirmation and books the home's
energy from it; the journal and the checkpoints
(:mod:`greenloc.live.journal`, :mod:`greenloc.live.checkpoint`) make a restart
lose nothing. See ``docs/live.md``.

The package's names are imported when first used (:pep:`562`): ``greenloc.cli`` imports
the commands' options (:mod:`greenloc.live.options`) without the service.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from greenloc.live.adapters import REASONS
    from greenloc.live.config import LiveConfig, live_config
    from greenloc.live.engine import Engine
    from greenloc.live.messages import CLOCKS
    from greenloc.live.options import ReplayOptions, ServeOptions
    from greenloc.live.replay import replay_recording
    from greenloc.live.service import serve

_HOMES = {"CLOCKS": "messages", "REASONS": "adapters", "Engine": "engine",
          "LiveConfig": "config", "live_config": "config", "ReplayOptions": "options",
          "ServeOptions": "options", "replay_recording": "replay", "serve": "service"}
"""Each name of the package, by the module that defines it."""

__all__ = ["CLOCKS", "REASONS", "Engine", "LiveConfig", "ReplayOptions", "ServeOptions",
           "live_config", "replay_recording", "serve"]


def __getattr__(name: str) -> Any:
    """A name of :data:`__all__`, imported from its module at its first use."""
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
