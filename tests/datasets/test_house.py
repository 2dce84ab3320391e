"""The packaged SPHERE house geometry."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

import numpy as np
import pytest

from greenloc.datasets import available_houses, house_from_dict, load_house
from greenloc.errors import GreenlocError
from greenloc.home.recording import House

from .conftest import APS, ROOMS


@pytest.fixture(scope="module")
def house() -> House:
    return load_house("sphere")


@pytest.fixture(scope="module")
def doc() -> dict[str, Any]:
    res = resources.files("greenloc.datasets") / "data" / "sphere_house.json"
    return json.loads(res.read_text(encoding="utf-8"))


def test_nine_rooms_in_rooms_json_order(house: House) -> None:
    assert house.locations == tuple(ROOMS)
    assert house.n_locations == 9
    assert house.centroids_m.shape == (9, 3)
    assert house.ap_names == tuple(APS)
    assert "sphere" in available_houses()


def test_cameras_cover_hall_kitchen_living(house: House) -> None:
    assert house.oracle_locations == {
        "camera:hallway": "hall", "camera:kitchen": "kitchen", "camera:living_room": "living"}
    assert house.oracle_index("camera:kitchen") == house.index("kitchen")


def test_distances_symmetric_zero_diagonal(house: House) -> None:
    d = house.distance_matrix_m
    np.testing.assert_allclose(d, d.T)
    np.testing.assert_array_equal(np.diag(d), 0.0)
    off = d[~np.eye(9, dtype=bool)]
    assert (off > 0.5).all()  # every room is somewhere else
    assert d.max() < 15.0  # a terraced house: about 5 m x 10.6 m x 3 m
    i, j = house.index("kitchen"), house.index("bed2")
    assert d[i, j] == pytest.approx(float(np.linalg.norm(house.centroids_m[i]
                                                         - house.centroids_m[j])))


def test_two_floors_separated_in_z(house: House) -> None:
    z = dict(zip(house.locations, house.centroids_m[:, 2], strict=True))
    ground = ["hall", "kitchen", "living", "study"]
    first = ["bath", "bed1", "bed2", "toilet"]
    assert max(z[r] for r in ground) + 2.5 <= min(z[r] for r in first)
    assert max(z[r] for r in ground) < z["stairs"] < min(z[r] for r in first)
    for r in ground:
        assert house.floors[house.index(r)] == "ground"
    for r in first:
        assert house.floors[house.index(r)] == "first"


def test_rooms_stacked_as_on_the_floorplan(house: House) -> None:
    c = {r: house.centroids_m[house.index(r)] for r in house.locations}
    # bedroom 2 above the lounge, the first-floor bedroom 1 above the study,
    # the bathroom above the kitchen: same footprint, within a metre
    for up, down in (("bed2", "living"), ("bed1", "study"), ("bath", "kitchen")):
        assert np.hypot(*(c[up][:2] - c[down][:2])) < 1.0
    assert np.hypot(*(c["stairs"][:2] - c["hall"][:2])) < 2.5


def test_centroids_are_the_area_weighted_parts(house: House, doc: dict[str, Any]) -> None:
    for name in house.locations:
        parts = doc["rooms"][name]["parts"]
        area = np.array([(p["x_m"][1] - p["x_m"][0]) * (p["y_m"][1] - p["y_m"][0])
                         for p in parts])
        centre = np.array([[sum(p["x_m"]) / 2, sum(p["y_m"]) / 2, p["z_m"]] for p in parts])
        assert (area > 0).all()
        expected = (area[:, None] * centre).sum(axis=0) / area.sum()
        np.testing.assert_allclose(house.centroids_m[house.index(name)], expected, atol=1e-3)


def test_unknown_names_list_the_valid_ones(house: House) -> None:
    with pytest.raises(GreenlocError, match=r"unknown location 'garage'.*bath, bed1"):
        house.index("garage")
    with pytest.raises(GreenlocError, match="unknown oracle sensor"):
        house.oracle_index("camera:garden")
    with pytest.raises(GreenlocError, match=r"unknown house 'castle'.*sphere"):
        load_house("castle")


def test_house_validation() -> None:
    with pytest.raises(GreenlocError, match="shape"):
        House(name="x", locations=("a", "b"), centroids_m=np.zeros((3, 3)))
    with pytest.raises(GreenlocError, match="twice"):
        House(name="x", locations=("a", "a"), centroids_m=np.zeros((2, 3)))
    with pytest.raises(GreenlocError, match="unknown location 'c'"):
        House(name="x", locations=("a",), centroids_m=np.zeros((1, 3)),
              oracle_locations={"camera:c": "c"})
    with pytest.raises(GreenlocError, match="malformed"):
        house_from_dict({"locations": ["a"], "rooms": {}})
