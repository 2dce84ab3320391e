"""An oracle's MQTT switch, read by the live service from the deployment: the presets
expand, and a bad switch is refused naming the file, the line and the oracle, as the
format's own messages do."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from greenloc.datasets import load_house, sphere_oracles
from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment, read_deployment, write_deployment
from greenloc.live.actuators import build_switches
from greenloc.live.config import live_config
from greenloc.live.switches import Actuator, actuators, switched_by
from tests.home.test_deployment import PLUGS, TOML, write
from tests.live import synth


def test_the_presets_expand_into_a_switch(tmp_path: Path) -> None:
    dep = read_deployment(write(tmp_path, PLUGS))
    assert actuators(dep) == {
        "camera:kitchen": Actuator("switch", "cmnd/plug_kitchen/POWER", "ON", "OFF",
                                   "stat/plug_kitchen/POWER", "ON", "OFF", ""),
        "pir:downstairs": Actuator("switch", "zigbee2mqtt/plug_pir/set", '{"state": "ON"}',
                                   '{"state": "OFF"}', "zigbee2mqtt/plug_pir", "ON", "OFF",
                                   "state")}
    assert actuators(read_deployment(write(tmp_path))) == {
        "camera:kitchen": Actuator("frigate_detect"), "pir:downstairs": Actuator("never")}


def test_the_sphere_nodes_are_tasmota_plugs() -> None:
    house = load_house("sphere")
    dep = Deployment(name="sphere", locations=house.locations, coords_m=house.centroids_m,
                     ap_names=("ap",), oracles=sphere_oracles(house))
    plug = actuators(dep)["camera:hallway"]
    assert (plug.command_topic, plug.state_topic) == ("cmnd/sphere_camera_hallway/POWER",
                                                      "stat/sphere_camera_hallway/POWER")


def test_a_switch_given_in_python_is_written_and_read_back(tmp_path: Path) -> None:
    plug = Actuator("switch", "home/plug/set", "1", "0", "home/plug", "on", "off", "power")
    dep = synth.deployment(actuators={"camera:living": plug})
    assert dep.oracle("camera:living") == switched_by(synth.deployment().oracle(
        "camera:living"), plug)
    again = read_deployment(write_deployment(dep, tmp_path / "deployment.toml"))
    assert actuators(again)["camera:living"] == plug


SWITCH = ('actuator = { type = "switch", command_topic = "home/plug/set", payload_on = "1", '
          'payload_off = "0", state_topic = "home/plug", state_on = "on", state_off = "off", '
          'state_key = "power" }')
BAD_SWITCHES = [
    ("preset without device", 'actuator = "tasmota"', r"'tasmota' needs its device"),
    ("device with a slash", 'actuator = { type = "tasmota", device = "a/b" }',
     r"device must be the tasmota device's topic name"),
    ("switch without state topic", SWITCH.replace('state_topic = "home/plug", ', ''),
     r"a switch needs state_topic"),
    ("switch with a wildcard", SWITCH.replace("home/plug/set", "home/+/set"),
     r"command_topic 'home/\+/set' must be one MQTT topic"),
    ("own command as state", SWITCH.replace('"home/plug"', '"home/plug/set"'),
     r"command_topic and state_topic are both"),
    ("same payloads", SWITCH.replace('payload_off = "0"', 'payload_off = "1"'),
     r"on and off payloads \(and states\) must differ"),
    ("unknown switch key", SWITCH.replace("state_key", "state_path"),
     r"unknown key\(s\) state_path"),
]


@pytest.mark.parametrize(("line", "pattern"), [pytest.param(li, p, id=i)
                                               for i, li, p in BAD_SWITCHES])
def test_a_bad_switch_names_the_file_the_oracle_and_the_key(tmp_path: Path, line: str,
                                                            pattern: str) -> None:
    path = write(tmp_path, TOML.replace("switch_on_j = 2.0\n", f"switch_on_j = 2.0\n{line}\n"))
    dep = read_deployment(path)  # the format carries it (a misspelt name it refuses itself:
    # tests/home/test_deployment.py); greenloc run books it as a plug
    with pytest.raises(GreenlocError) as info:
        actuators(dep)
    message = str(info.value)
    assert message.startswith(f"{path}: line "), message
    assert "[[oracles]] 'camera:kitchen'" in message and "\n" not in message
    assert re.search(pattern, message), message


def test_the_service_refuses_a_bad_switch_when_it_builds_its_switches(tmp_path: Path) -> None:
    path = write(tmp_path, TOML.replace("switch_on_j = 2.0\n",
                                        'switch_on_j = 2.0\nactuator = "tasmota"\n'))
    dep = read_deployment(path)
    with pytest.raises(GreenlocError, match=rf"^{re.escape(str(path))}: line \d+: "
                                            r"\[\[oracles\]\] 'camera:kitchen': 'tasmota' "
                                            r"needs its device"):
        build_switches(live_config(dep), dep)


def test_a_switch_kept_on_loses_its_switch_not_the_file_in_messages(tmp_path: Path) -> None:
    path = write(tmp_path, TOML.replace("switch_on_j = 2.0\n",
                                        'switch_on_j = 2.0\nactuator = "tasmota"\n'))
    dep = read_deployment(path)
    kept = dep.never_switching(["camera:kitchen"])
    assert actuators(kept)["camera:kitchen"] == Actuator("never")
    assert kept.locate("oracles", 0, "actuator", "camera:kitchen") == \
        dep.locate("oracles", 0, "actuator", "camera:kitchen")
    assert kept.locate("oracles", 0).startswith(f"{path}: line ")


def test_the_formats_preset_names_are_the_services_presets() -> None:
    """The format refuses a switch of another name when the file is read; the service
    expands exactly those names into topics."""
    from greenloc.home.deployment import SWITCH_PRESET_NAMES
    from greenloc.live.switches import SWITCH_PRESETS

    assert set(SWITCH_PRESET_NAMES) == set(SWITCH_PRESETS)

