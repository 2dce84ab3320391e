"""What every adapter of named weak sensors shares: the sensor names on the broker
mapped to the deployment's oracles, the topic of each, and the lookup of a topic's
sensor."""

from __future__ import annotations

from collections.abc import Mapping

from greenloc.home.deployment import Deployment
from greenloc.live.messages import Clock, Reject
from greenloc.live.topics import Template


class NamedSensors:
    """Sensors named by the ``{sensor}`` level of one topic template.

    Parameters
    ----------
    topic : str
        The topic template (with ``{sensor}``).
    names : mapping of str to str
        Sensor name on the broker -> oracle of the deployment.
    deployment : Deployment
        The oracles and the locations they cover.
    clock : {"wall", "payload"}
        Where time comes from.
    what : str
        The sensor's name in messages (``"PIR"``, ``"door"``).
    """

    def __init__(self, topic: str, names: Mapping[str, str], deployment: Deployment,
                 clock: Clock, what: str) -> None:
        self.topic = Template(topic)
        self.clock: Clock = clock
        self.what = what
        index = {o.name: k for k, o in enumerate(deployment.oracles)}
        self._oracle = {s: index[o] for s, o in names.items()}
        self._covers = {k: tuple(deployment.locations.index(c) for c in o.covers)
                        for k, o in enumerate(deployment.oracles)}
        self._locations = deployment.locations

    def subscriptions(self) -> list[str]:
        """The topic of each sensor named."""
        return [self.topic.fill(sensor=name) for name in sorted(self._oracle)]

    def claims(self, slots: dict[str, str]) -> bool:
        """Whether the topic names one of the sensors."""
        return slots["sensor"] in self._oracle

    def sensor_of(self, slots: dict[str, str]) -> tuple[str, int]:
        """The topic's sensor and its oracle index, or :class:`Reject`."""
        sensor = slots["sensor"]
        oracle = self._oracle.get(sensor)
        if oracle is None:
            raise Reject("unknown_sensor", f"{self.what} {sensor!r}")
        return sensor, oracle
