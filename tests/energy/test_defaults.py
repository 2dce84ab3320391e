"""The sourced defaults: figures per sensor type, the SPHERE deployment and the simulation."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from greenloc.energy import (
    ACTUATOR_TYPES,
    SENSOR_DEFAULTS,
    SENSOR_TYPES,
    EnergyModel,
    actuator_cut,
    camera_node,
    defaults,
    deployment_energy_model,
    door_node,
    pir_node,
    sensor_power,
    simulation_energy_model,
)
from greenloc.errors import GreenlocError


@dataclass(frozen=True)
class Oracle:
    """An oracle as a deployment describes it (what deployment_energy_model reads)."""

    name: str
    sensor: str
    is_hard: bool
    active_w: float | None = None
    standby_w: float | None = None
    switch_on_j: float | None = None
    actuator_type: str = "switch"


def _sphere_model() -> EnergyModel:
    """The SPHERE house's power model, from its oracles."""
    from greenloc.datasets import SPHERE_N_APS, sphere_oracles

    return deployment_energy_model(sphere_oracles(), SPHERE_N_APS)


def test_sphere_model_has_the_house_sensors() -> None:
    model = _sphere_model()
    assert model.n_aps == 4
    names = [o.name for o in model.oracles]
    assert names == [f"camera:{c}" for c in ("hallway", "kitchen", "living_room")] + [
        f"pir:{r}" for r in ("bath", "bed1", "bed2", "hall", "kitchen", "living", "stairs",
                             "study", "toilet")]
    kinds = {o.name.split(":")[0]: o.kind for o in model.oracles}
    assert kinds == {"camera": "hard", "pir": "weak"}


def test_sphere_model_figures() -> None:
    """The figures of docs/energy.md: the SPHERE oracles, each node behind a plug, and
    the same house with the default actuators (the cameras' Frigate detection, the PIRs
    never switched)."""
    model = _sphere_model()
    assert model.always_on_w == 100e-6 + 4 * 0.400 * 5.1
    assert model.oracle_active_w == pytest.approx(52.505049, rel=1e-12)
    assert model.oracle_active_w == 3 * camera_node("c").active_w + 9 * pir_node("p").active_w
    assert model.oracle_standby_w == pytest.approx(15.0375, rel=1e-12)
    assert model.oracle_switch_on_j == pytest.approx(262.65147, rel=1e-12)
    from dataclasses import replace

    from greenloc.datasets import SPHERE_N_APS, sphere_oracles
    from greenloc.home.deployment import default_actuator

    plain = [replace(o, actuator=default_actuator(o.kind, o.sensor), switch=None)
             for o in sphere_oracles()]
    detect = deployment_energy_model(plain, SPHERE_N_APS)
    # detection off cuts the 2 W inference of each camera only; the PIRs stay on
    assert detect.oracle_standby_w == pytest.approx(52.505049 - 3 * 2.0, rel=1e-12)
    assert detect.oracle_switch_on_j == 0.0


def test_each_actuator_cuts_what_switching_it_off_stops() -> None:
    """Detection off: the inference; the camera off in Frigate: decoding and detection;
    a plug: the whole camera (the sensor type's own figures); never: nothing."""
    on = camera_node("c").active_w
    cuts = {a: actuator_cut("c", "camera", a) for a in ACTUATOR_TYPES}
    assert cuts["frigate_detect"].standby_w == pytest.approx(on - defaults.DETECT_W)
    assert cuts["frigate_camera"].standby_w == pytest.approx(
        on - defaults.DETECT_W - defaults.DECODE_W)
    assert cuts["frigate_camera"].standby_w == pytest.approx(2.5 + 5.0)  # streams, idles
    assert (cuts["switch"].standby_w, cuts["switch"].switch_on_j) == (
        camera_node("c").standby_w, camera_node("c").switch_on_j)
    assert (cuts["never"].standby_w, cuts["never"].switch_on_j) == (on, 0.0)
    standby = [cuts[a].standby_w for a in ("never", "frigate_detect", "frigate_camera",
                                          "switch")]
    assert standby == sorted(standby, reverse=True)  # each cuts more than the one before
    assert "coral.ai" in cuts["frigate_detect"].source
    assert "assumption:" in cuts["frigate_camera"].source
    assert actuator_cut("p", "pir", "never").standby_w == pir_node("p").active_w
    assert actuator_cut("d", "door", "never") == actuator_cut("d", "door", "switch")
    with pytest.raises(GreenlocError, match="cannot be switched by 'frigate_detect'"):
        actuator_cut("p", "pir", "frigate_detect")
    model = deployment_energy_model([Oracle("cam", "camera", True, actuator_type="never"),
                                     Oracle("cam2", "camera", True, standby_w=1.0,
                                            actuator_type="frigate_detect")], n_aps=1)
    assert model.oracles[0].standby_w == on and model.oracles[0].switch_on_j == 0.0
    assert model.oracles[1].standby_w == 1.0  # a figure given wins over the actuator's


def test_sphere_model_is_built_from_any_oracle_list() -> None:
    model = deployment_energy_model([Oracle("camera:kitchen", "camera", True)], 3)
    assert model.n_aps == 3
    assert model.oracles == (camera_node("camera:kitchen"),)


def test_default_numbers_follow_their_sources() -> None:
    assert defaults.WEARABLE_W == 100e-6                  # < 100 uW (Fafoutis et al. 2016)
    assert defaults.AP_W == pytest.approx(2.04)           # 400 mA at 5.1 V
    camera = camera_node("camera:x")
    assert camera.active_w == pytest.approx(2.5 + 15.0)   # Xtion PRO + NUC
    assert camera.standby_w == pytest.approx(0.0125 + 5.0)
    assert camera.switch_on_j == pytest.approx(5.0 * 17.5)
    assert camera.kind == "hard"
    pir = pir_node("pir:x")
    assert pir.active_w == pytest.approx(170e-6 * 3.3)    # EKMC: 170 uA at 3.3 V
    assert pir.standby_w == 0.0
    assert pir.switch_on_j == pytest.approx(30.0 * 170e-6 * 3.3)
    assert pir.kind == "weak"


def test_door_contact_figures() -> None:
    door = door_node("door:front")
    # a CR1632 cell (3 V, 130 mAh = 1404 J) spread over two years
    assert door.active_w == pytest.approx(0.130 * 3600 * 3.0 / (2 * 365.25 * 86400), rel=1e-12)
    assert door.active_w == pytest.approx(22.2e-6, rel=1e-2)
    assert door.standby_w == door.active_w    # a battery contact cannot be powered down
    assert door.switch_on_j == 0.0
    assert door.kind == "weak"
    assert "CR1632" in door.source and "assumption:" in door.source


def test_every_sensor_type_has_sourced_defaults() -> None:
    assert SENSOR_TYPES == ("camera", "pir", "door")
    assert set(SENSOR_DEFAULTS) == set(SENSOR_TYPES)
    for sensor in SENSOR_TYPES:
        figures = SENSOR_DEFAULTS[sensor]
        assert figures.source and "assumption:" in figures.source
        assert 0 <= figures.standby_w <= figures.active_w
        power = sensor_power(f"{sensor}:x", sensor)
        assert (power.active_w, power.standby_w, power.switch_on_j, power.source) == (
            figures.active_w, figures.standby_w, figures.switch_on_j, figures.source)
    assert sensor_power("d", "door", "hard").kind == "hard"
    with pytest.raises(GreenlocError, match="unknown sensor type 'lidar'"):
        sensor_power("x", "lidar")
    with pytest.raises(GreenlocError, match="kind must be one of"):
        sensor_power("x", "pir", "medium")


def test_every_default_cites_a_source_and_labels_its_assumptions() -> None:
    model = _sphere_model()
    assert "doi:10.1186/s13638-016-0534-3" in model.wearable_source
    assert model.ap_source.startswith("assumption:")
    assert "raspberrypi.org" in model.ap_source
    for oracle in model.oracles:
        assert oracle.source
        assert "assumption:" in oracle.source
    camera = model.oracles[0]
    assert "Xtion PRO" in camera.source and "NUC" in camera.source


def test_simulation_model_has_one_camera_per_oracle_cell() -> None:
    model = simulation_energy_model(n_aps=6, n_oracle_sensors=4)
    assert model.n_aps == 6
    assert [o.name for o in model.oracles] == ["camera:0", "camera:1", "camera:2", "camera:3"]
    assert all(o == camera_node(o.name) for o in model.oracles)
    assert model.always_on_w == pytest.approx(100e-6 + 6 * 2.04)
    assert simulation_energy_model(5, 0).oracles == ()
    with pytest.raises(GreenlocError, match="n_oracle_sensors must be a whole number >= 0"):
        simulation_energy_model(5, -1)


def test_deployment_energy_model_takes_given_figures_and_defaults_the_rest() -> None:
    model = deployment_energy_model([Oracle("cam", "camera", True, 3.5, 0.3, 5.0),
                                     Oracle("pir", "pir", False, active_w=0.05),
                                     Oracle("cam2", "camera", True),
                                     Oracle("door", "door", False)], n_aps=2)
    cam, pir, cam2, door = model.oracles
    assert (cam.active_w, cam.standby_w, cam.switch_on_j) == (3.5, 0.3, 5.0)
    assert cam.source == "deployment.toml" and cam.kind == "hard"
    default_pir = pir_node("pir")
    assert (pir.active_w, pir.standby_w) == (0.05, default_pir.standby_w)
    assert pir.kind == "weak" and "defaults otherwise" in pir.source
    assert cam2 == camera_node("cam2")
    assert door == door_node("door")
    assert model.n_aps == 2


def test_the_sensor_type_not_the_kind_chooses_the_defaults() -> None:
    """A weak camera keeps the camera's figures; a hard door contact the door's."""
    weak_camera, hard_door = deployment_energy_model(
        [Oracle("cam", "camera", False), Oracle("door", "door", True)], n_aps=1).oracles
    assert weak_camera.kind == "weak" and weak_camera.active_w == camera_node("c").active_w
    assert hard_door.kind == "hard" and hard_door.active_w == door_node("d").active_w
