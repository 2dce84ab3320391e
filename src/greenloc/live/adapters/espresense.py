"""ESPresense: RSS readings of BLE devices from the nodes in the rooms.

A node publishes each device it hears on ``espresense/devices/<device id>/<node>``
(``[live] rss_topic``), a JSON object whose ``rssi`` is the RSS in dBm; ``id``,
``distance``, ``rssi@1m``, ... are ignored. The node names map to the deployment's
access points by ``[live] node_ap``.
"""

from __future__ import annotations

from typing import Any

from greenloc.home.deployment import Deployment
from greenloc.home.folder import RSS_MAX_DBM, RSS_MIN_DBM
from greenloc.live.config import LiveConfig, node_names
from greenloc.live.messages import (
    Clock,
    Reject,
    RssReading,
    finite_number,
    json_object,
    message_time,
)
from greenloc.live.topics import DeviceFilter, Template

KIND = "rss"
"""The counter of the accepted messages."""

REASONS: dict[str, str] = {
    "unknown_node": "RSS from a node that is not an access point of the deployment",
    "missing_rssi": "RSS message without an rssi field",
    "non_numeric_rssi": "rssi is not a finite number",
    "rss_out_of_range": f"rssi outside [{RSS_MIN_DBM:g}, {RSS_MAX_DBM:g}] dBm",
}
"""Why an ESPresense message is dropped."""


class EspresenseRss:
    """Reads the RSS of the devices the service localises.

    Parameters
    ----------
    config : LiveConfig
        The topic and the node map.
    deployment : Deployment
        The access points.
    clock : {"wall", "payload"}
        Where time comes from.
    devices : DeviceFilter
        The devices to localise; readings of other devices are not the service's.
    """

    kind = KIND

    def __init__(self, config: LiveConfig, deployment: Deployment, clock: Clock,
                 devices: DeviceFilter) -> None:
        self.topic = Template(config.topics.rss_topic)
        self.clock: Clock = clock
        self.devices = devices
        self._ap = {node: deployment.ap_names.index(ap)
                    for node, ap in node_names(config, deployment).items()}

    def subscriptions(self) -> list[str]:
        """One filter per device id, or any device for patterns."""
        if self.devices.literal:
            return [self.topic.fill(device=d, node="+") for d in self.devices.patterns]
        return [self.topic.fill(device="+", node="+")]

    def claims(self, slots: dict[str, str]) -> bool:
        """Every topic of the template is ESPresense's."""
        return True

    def parse(self, slots: dict[str, str], payload: bytes, now_s: float) -> RssReading | None:
        """The reading, None for a device that is not localised, or :class:`Reject`."""
        device, node = slots["device"], slots["node"]
        if not self.devices(device):
            return None
        try:
            ap = self._ap.get(node)
            if ap is None:
                raise Reject("unknown_node", f"node {node!r} is no access point")
            doc = json_object(payload)
            t = message_time(doc, self.clock, now_s)
            if "rssi" not in doc:
                raise Reject("missing_rssi", "no rssi field")
            value = finite_number(doc["rssi"])
            if value is None:
                raise Reject("non_numeric_rssi", f"rssi is {repr(doc['rssi'])[:40]}")
            if not RSS_MIN_DBM <= value <= RSS_MAX_DBM:
                raise Reject("rss_out_of_range", f"rssi {value!r} dBm")
        except Reject as exc:
            exc.device = device
            raise
        return RssReading(t, device, ap, value, node)


def reading(device: str, rss_dbm: float, t: float) -> dict[str, Any]:
    """The payload a node sends for one reading (with the replay's ``timestamp``)."""
    return {"id": device, "rssi": rss_dbm, "timestamp": t}
