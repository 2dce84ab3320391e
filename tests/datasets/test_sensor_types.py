"""Sensor types in the format: a door contact from deployment.toml to its recording's
weak evidence and its energy; the SPHERE house's oracles and their power model; the
datasets modules import each other without cycles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import greenloc.datasets
from greenloc.datasets import SPHERE_N_APS, load_house, sphere_oracles
from greenloc.energy import (
    SENSOR_DEFAULTS,
    camera_node,
    deployment_energy_model,
    door_node,
    pir_node,
    play_energy,
)
from greenloc.energy import SENSOR_TYPES as ENERGY_SENSOR_TYPES
from greenloc.errors import GreenlocError
from greenloc.home.deployment import SENSOR_TYPES, Deployment, read_deployment
from greenloc.home.folder import read_recording
from greenloc.observations import NO_LABEL

DEPLOYMENT = """\
schema_version = 1
name = "flat"

[[locations]]
name = "hall"
x = 0.0
y = 0.0
z = 1.0

[[locations]]
name = "kitchen"
x = 4.0
y = 0.0
z = 1.0

[[access_points]]
name = "ap1"

[[oracles]]
name = "camera:kitchen"
kind = "hard"
covers = ["kitchen"]

[[oracles]]
name = "door:front"
kind = "weak"
sensor = "door"
covers = ["hall"]

[[oracles]]
name = "pir:hall"
kind = "weak"
covers = ["hall"]
"""


def house(tmp_path: Path) -> Path:
    (tmp_path / "deployment.toml").write_text(DEPLOYMENT)
    rec = tmp_path / "monday"
    rec.mkdir()
    (rec / "rss.csv").write_text("t,ap1\n0.2,-60\n1.5,-61\n2.5,-62\n3.5,-63\n")
    (rec / "oracles.csv").write_text(
        "sensor,start,end,location\n"
        "door:front,0.5,0.5,\n"        # the door opens: window 0
        "door:front,2.25,2.75,\n"      # open for half a second in window 2
        "camera:kitchen,3.2,3.2,\n")
    return tmp_path


def test_the_format_and_the_energy_know_the_same_sensor_types() -> None:
    assert SENSOR_TYPES == ENERGY_SENSOR_TYPES == tuple(SENSOR_DEFAULTS)


def test_a_door_contact_is_read_as_weak_evidence(tmp_path: Path) -> None:
    root = house(tmp_path)
    d = read_deployment(root)
    door = d.oracle("door:front")
    assert (door.kind, door.sensor) == ("weak", "door")
    assert d.oracle("pir:hall").sensor == "pir" and d.oracle("camera:kitchen").sensor == "camera"
    rec = read_recording(root / "monday", d)
    hall, kitchen = 0, 1
    np.testing.assert_array_equal(rec.weak_labels["door:front"], [hall, NO_LABEL, hall, NO_LABEL])
    np.testing.assert_allclose(rec.weak_active_s["door:front"], [0.0, 0.0, 0.5, 0.0])
    np.testing.assert_array_equal(rec.weak_labels["pir:hall"], [NO_LABEL] * 4)
    assert "door:front" not in rec.oracle_labels        # never a hard label
    np.testing.assert_array_equal(rec.weak_states(), [hall, NO_LABEL, hall, NO_LABEL])
    np.testing.assert_array_equal(rec.oracle_states(), [NO_LABEL, NO_LABEL, NO_LABEL, kitchen])


def test_a_door_contact_draws_the_door_figures(tmp_path: Path) -> None:
    d = read_deployment(house(tmp_path))
    model = deployment_energy_model(d.oracles, len(d.ap_names))
    cam, door, pir = model.oracles
    assert door == door_node("door:front")
    # on, the type's figures; off, what their default actuators leave (detection off, the
    # PIR never switched)
    assert cam.active_w == camera_node("camera:kitchen").active_w
    assert pir.active_w == pir.standby_w == pir_node("pir:hall").active_w
    # one play of 60 s with the oracles on, one off: the door's part is the same in both
    parts = play_energy(model, [60.0, 60.0], [60.0, 0.0])
    door_only = deployment_energy_model([d.oracle("door:front")], 1)
    np.testing.assert_allclose(play_energy(door_only, [60.0, 60.0], [60.0, 0.0]).oracle_j,
                               [60.0 * door.active_w, 60.0 * door.standby_w], rtol=1e-15)
    assert parts.oracle_j[0] == pytest.approx(
        60.0 * (cam.active_w + door.active_w + pir.active_w)
        + cam.switch_on_j + pir.switch_on_j, rel=1e-14)


def test_the_sphere_oracles_are_the_converted_deployments() -> None:
    oracles = sphere_oracles()
    assert [o.name for o in oracles] == [
        "camera:hallway", "camera:kitchen", "camera:living_room",
        *(f"pir:{r}" for r in load_house("sphere").locations)]
    assert {o.name: o.covers for o in oracles if o.is_hard} == {
        "camera:hallway": ("hall",), "camera:kitchen": ("kitchen",),
        "camera:living_room": ("living",)}
    assert {(o.kind, o.sensor) for o in oracles} == {("hard", "camera"), ("weak", "pir")}
    assert SPHERE_N_APS == len(load_house("sphere").ap_names) == 4
    assert sphere_oracles(cameras=("kitchen",), pir_rooms=()) == oracles[1:2]
    with pytest.raises(GreenlocError, match=r"cameras: \['garage'\] are not SPHERE cameras"):
        sphere_oracles(cameras=("kitchen", "garage"))
    with pytest.raises(GreenlocError, match="pir_rooms must be a sequence of rooms"):
        sphere_oracles(pir_rooms="hall")


def test_the_sphere_energy_model_is_built_from_the_sphere_oracles() -> None:
    model = deployment_energy_model(sphere_oracles(), SPHERE_N_APS)
    # docs/energy.md's figures, from the sensor types' defaults, every SPHERE node behind
    # a plug (switched whole, as the paper books it)
    assert model.always_on_w == pytest.approx(8.1601, rel=1e-12)
    assert model.oracle_active_w == pytest.approx(52.505049, rel=1e-12)
    assert model.oracle_standby_w == pytest.approx(15.0375, rel=1e-12)
    assert model.oracle_switch_on_j == pytest.approx(262.65147, rel=1e-12)
    assert {o.actuator_type for o in sphere_oracles()} == {"switch"}
    assert sphere_oracles()[0].switch == {"type": "tasmota", "device": "sphere_camera_hallway"}


def test_the_sphere_deployment_uses_the_sphere_oracles(sphere_dir: Path) -> None:
    from greenloc.datasets.sphere import find_metadata_dir, list_sequences, read_metadata

    h = load_house("sphere")
    meta = read_metadata(find_metadata_dir(list_sequences(sphere_dir)[0]), h)
    d = greenloc.datasets.sphere_deployment(meta, h)
    assert isinstance(d, Deployment) and d.oracles == sphere_oracles()
