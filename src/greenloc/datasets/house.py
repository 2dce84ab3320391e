"""The houses shipped with greenloc: the SPHERE house's locations, centroids and
cameras (``datasets/data/<name>_house.json``), read into a
:class:`~greenloc.home.recording.House`."""

from __future__ import annotations

import json
from collections.abc import Mapping
from importlib import resources
from typing import Any

import numpy as np

from greenloc.errors import GreenlocError
from greenloc.home.recording import House

_HOUSE_SUFFIX = "_house.json"


def available_houses() -> list[str]:
    """Names accepted by :func:`load_house`."""
    data = resources.files("greenloc.datasets") / "data"
    return sorted(p.name[: -len(_HOUSE_SUFFIX)] for p in data.iterdir()
                  if p.name.endswith(_HOUSE_SUFFIX))


def load_house(name: str = "sphere") -> House:
    """The house geometry shipped with greenloc (``datasets/data/<name>_house.json``)."""
    res = resources.files("greenloc.datasets") / "data" / f"{name}{_HOUSE_SUFFIX}"
    if not res.is_file():
        raise GreenlocError(
            f"unknown house {name!r}; available: {', '.join(available_houses()) or '(none)'}")
    return house_from_dict(json.loads(res.read_text(encoding="utf-8")), source=res.name)


def house_from_dict(doc: Mapping[str, Any], source: str = "house") -> House:
    """Build a :class:`House` from the JSON layout of ``sphere_house.json``."""
    try:
        locations = tuple(str(x) for x in doc["locations"])
        rooms = doc["rooms"]
        centroids = np.array([rooms[loc]["centroid_m"] for loc in locations], dtype=np.float64)
        floors = tuple(str(rooms[loc].get("floor", "")) for loc in locations)
        oracles = {str(k): str(v) for k, v in doc.get("oracle_locations", {}).items()}
        aps = tuple(str(a) for a in doc.get("access_points", ()))
        name = str(doc.get("name", source))
    except (KeyError, TypeError, ValueError) as exc:
        raise GreenlocError(f"{source}: malformed house description ({exc!r})") from None
    return House(name=name, locations=locations, centroids_m=centroids,
                 oracle_locations=oracles, ap_names=aps, floors=floors)
