"""``greenloc serve --forget PATTERN``: remove from the broker the retained topics of
devices a state folder no longer serves, then exit.

The broker is the only one that knows which retained topics exist, so they are found
there: a clean session subscribes to the discovery configs
(``<prefix>/+/+/config``, ``<prefix>/+/+/+/config``) and to the service's
``<base>/+/location``, ``play``, ``stats`` and ``presence``; the broker sends every
retained message at once, so once none came for :data:`SETTLE_S` all are in. A
discovery config is greenloc's when its device's manufacturer (or its ``origin``) is
greenloc, and its device is the one of its state or attributes topic
(``<base>/<device>/...``): configs of earlier versions (another topic layout, another
``unique_id``) are found too. Each topic of a device the patterns match and the state
folder does not serve (no device folder, no place in its bootstrap) gets an empty
retained message, which deletes it (and the Home Assistant entity of a config).
"""

from __future__ import annotations

import fnmatch
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from greenloc.errors import GreenlocError
from greenloc.home.deployment import read_deployment
from greenloc.live.bootstrap import BOOTSTRAP_FILE
from greenloc.live.checkpoint import DEVICES_DIR, StateDir, safe_name
from greenloc.live.config import LiveConfig, check_device_pattern, live_config
from greenloc.live.mqtt import Credentials, Link, make_client, parse_broker
from greenloc.live.publishers import ORIGIN

SETTLE_S = 1.0
"""The retained messages are all in once none came for this long after subscribing."""
MAX_COLLECT_S = 30.0
"""Longest time spent collecting (a broker that never goes quiet)."""
LEAVES = ("location", "play", "stats", "presence")
"""The service's retained topics of a device, ``<base>/<device>/<leaf>``."""


def subscriptions(config: LiveConfig) -> list[str]:
    """The topic filters that bring every retained topic of greenloc's."""
    prefix, base = config.topics.discovery_prefix, config.topics.base_topic
    return [f"{prefix}/+/+/config", f"{prefix}/+/+/+/config",
            *(f"{base}/+/{leaf}" for leaf in LEAVES)]


def device_of(config: LiveConfig, topic: str, payload: bytes) -> str | None:
    """The device whose retained message ``topic`` holds (None: not greenloc's)."""
    base = config.topics.base_topic.split("/")
    parts = topic.split("/")
    if len(parts) == len(base) + 2 and parts[:len(base)] == base and parts[-1] in LEAVES:
        return parts[len(base)]
    try:
        doc = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return None
    if not isinstance(doc, dict) or not _ours(doc):
        return None
    for key in ("state_topic", "json_attributes_topic"):
        value = doc.get(key)
        if isinstance(value, str) and value != topic:
            device = device_of(config, value, b"")
            if device is not None:
                return device
    return None


def _ours(doc: dict[str, Any]) -> bool:
    device, origin = doc.get("device"), doc.get("origin")
    return (isinstance(device, dict) and device.get("manufacturer") == ORIGIN) or \
        (isinstance(origin, dict) and origin.get("name") == ORIGIN)


def served(state: Path) -> set[str]:
    """The device folders' names of the state folder, and its bootstrap's devices."""
    folders = state / DEVICES_DIR
    names = {p.name for p in folders.iterdir() if p.is_dir()} if folders.is_dir() else set()
    boot = state / BOOTSTRAP_FILE
    if boot.is_file():
        try:
            with np.load(boot, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
            names |= {safe_name(str(d)) for d in meta.get("next_play", {})}
        except (OSError, ValueError, KeyError, EOFError, AttributeError) as exc:
            raise GreenlocError(f"{boot}: unreadable bootstrap checkpoint ({exc}); the state "
                                "folder is damaged") from None
    return names


def collect(link: Link, settle_s: float = SETTLE_S) -> dict[str, bytes]:
    """Topic -> payload of every retained message the link's subscriptions bring."""
    found: dict[str, bytes] = {}
    last = [time.monotonic()]

    def take(client: Any, _userdata: Any, message: Any) -> None:
        last[0] = time.monotonic()
        if message.retain and message.payload:
            found[message.topic] = bytes(message.payload)
        if message.qos:  # the link acknowledges by hand: the broker sends on
            client.ack(message.mid, message.qos)

    link.client.on_message = take
    link.start()
    start = time.monotonic()
    while time.monotonic() - last[0] < settle_s and time.monotonic() - start < MAX_COLLECT_S:
        link.loop(0.05)
    return found


def forget(deployment_file: str | os.PathLike[str], state: str | os.PathLike[str],
           patterns: tuple[str, ...], broker_url: str, credentials: Credentials,
           ca_file: str | os.PathLike[str] | None, log: Callable[[str], None],
           settle_s: float = SETTLE_S) -> dict[str, list[str]]:
    """Remove the retained topics of the devices ``patterns`` match that the stopped
    state folder ``state`` does not serve; ``{"removed": [...], "kept": [...]}``
    (device ids)."""
    config = live_config(read_deployment(deployment_file), deployment_file)
    patterns = tuple(check_device_pattern(p) for p in patterns)
    root = Path(state)
    if not root.is_dir():
        raise GreenlocError(f"--state {root}: no such folder; give the state folder of the "
                            "service whose devices stay (an empty folder keeps none)")
    StateDir.check_unlocked(root)  # a running service's devices are not ours to judge
    keep = served(root)
    broker = parse_broker(broker_url)
    client = make_client(f"greenloc-forget-{os.getpid()}-{time.monotonic_ns() % 10**9}",
                         credentials, broker, ca_file, clean_session=True)
    link = Link(client, broker, subscriptions(config), on_message=lambda *_: None,
                on_connect=lambda: None, quiet=True)
    try:
        retained = collect(link, settle_s)
        by_device: dict[str, list[str]] = {}
        for topic, payload in retained.items():
            device = device_of(config, topic, payload)
            if device is not None and any(fnmatch.fnmatchcase(device, p) for p in patterns):
                by_device.setdefault(device, []).append(topic)
        kept = sorted(d for d in by_device if safe_name(d) in keep)
        removed = sorted(d for d in by_device if safe_name(d) not in keep)
        infos = [client.publish(topic, b"", qos=1, retain=True)
                 for d in removed for topic in sorted(by_device[d])]
        deadline = time.monotonic() + 10.0
        while not all(i.is_published() for i in infos) and time.monotonic() < deadline:
            link.loop(0.05)
        if not all(i.is_published() for i in infos):
            raise GreenlocError(f"the broker {broker} did not take every removal within 10 s; "
                                "run --forget again")
    finally:
        link.stop()
    for device in removed:
        log(f"forgot {device!r}: {len(by_device[device])} retained topic(s) removed")
    for device in kept:
        log(f"kept {device!r}: {root} serves it")
    if not retained:
        log(f"no retained topic of greenloc under {', '.join(subscriptions(config))}: none "
            "left, or this user may not read them (the broker's ACL)")
    return {"removed": removed, "kept": kept}
