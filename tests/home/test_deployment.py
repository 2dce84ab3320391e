"""deployment.toml: reading, checking, writing (round trip), the House it gives."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.home.deployment import (
    SCHEMA_VERSION,
    SENSOR_TYPES,
    Deployment,
    Oracle,
    Timing,
    deployment_toml,
    play_windows,
    read_deployment,
    write_deployment,
)

TOML = """\
schema_version = 1
name = "flat"

[timing]
window_seconds = 0.5
play_seconds = 30

[[locations]]
name = "kitchen"
x = 1.0
y = 2.0
z = 1
floor = "ground"

[[locations]]
name = "living"
x = 4.0
y = 2.0
z = 1.0
floor = "ground"

[[locations]]
name = "bedroom"
x = 4.0
y = 2.0
z = 4.0
floor = "first"

[[access_points]]
name = "ap1"
position = [0.0, 0.0, 2.0]

[[access_points]]
name = "ap2"

[[oracles]]
name = "camera:kitchen"
kind = "hard"
covers = ["kitchen"]
active_w = 3.5
standby_w = 0.4
switch_on_j = 2.0

[[oracles]]
name = "pir:downstairs"
kind = "weak"
covers = ["living", "kitchen"]

[controller]
policy = "epsilon-greedy"
epsilon = 0.1

[live]
rss_topic = "espresense/devices/{device}/{node}"
node_ap = { node1 = "ap1", node2 = "ap2" }
camera_sensor = { kitchen_cam = "camera:kitchen" }
"""


def write(tmp_path: Path, text: str = TOML) -> Path:
    path = tmp_path / "deployment.toml"
    path.write_text(text)
    return path


def test_reads_every_part(tmp_path: Path) -> None:
    d = read_deployment(write(tmp_path))
    assert d.name == "flat"
    assert d.locations == ("kitchen", "living", "bedroom")
    np.testing.assert_array_equal(d.coords_m, [[1, 2, 1], [4, 2, 1], [4, 2, 4]])
    assert d.coords_m.shape == (3, 3) and d.coords_m.dtype == np.float64
    assert d.floors == ("ground", "ground", "first")
    assert d.ap_names == ("ap1", "ap2")
    assert d.ap_positions_m == ((0.0, 0.0, 2.0), None)
    cam, pir = d.oracles
    assert cam == Oracle("camera:kitchen", "hard", ("kitchen",), 3.5, 0.4, 2.0)
    assert pir == Oracle("pir:downstairs", "weak", ("living", "kitchen"))
    assert d.hard_oracles == (cam,) and d.weak_oracles == (pir,)
    assert d.timing == Timing(window_seconds=0.5, play_seconds=30.0)
    assert d.timing.play_windows == 60
    assert d.controller == {"policy": "epsilon-greedy", "epsilon": 0.1}
    assert d.live["node_ap"] == {"node1": "ap1", "node2": "ap2"}
    assert d.live["camera_sensor"] == {"kitchen_cam": "camera:kitchen"}
    assert d.oracle("pir:downstairs") is pir
    with pytest.raises(GreenlocError, match="no oracle 'pir:attic'"):
        d.oracle("pir:attic")


def test_house_of_a_deployment(tmp_path: Path) -> None:
    house = read_deployment(write(tmp_path)).house
    assert house.name == "flat"
    assert house.locations == ("kitchen", "living", "bedroom")
    assert house.oracle_locations == {"camera:kitchen": "kitchen"}  # hard oracles only
    assert house.ap_names == ("ap1", "ap2")
    assert house.floors == ("ground", "ground", "first")
    np.testing.assert_allclose(house.distance_matrix_m[0], [0.0, 3.0, np.sqrt(18.0)])


def test_defaults(tmp_path: Path) -> None:
    text = ('schema_version = 1\nname = "tiny"\n[[locations]]\nname = "a"\nx = 0\ny = 0\nz = 0\n'
            '[[access_points]]\nname = "ap"\n')
    d = read_deployment(write(tmp_path, text))
    assert d.timing == Timing(1.0, 60.0)
    assert d.oracles == () and d.controller == {} and d.live == {}
    assert d.floors == ("",) and d.house.floors == ()
    assert read_deployment(tmp_path).name == "tiny"  # a folder holding deployment.toml


def test_write_round_trips(tmp_path: Path) -> None:
    d = read_deployment(write(tmp_path))
    out = write_deployment(d, tmp_path / "out" / "copy.toml")
    again = read_deployment(out)
    assert again.to_dict() == d.to_dict()
    assert deployment_toml(again) == out.read_text()
    assert out.read_text().startswith(f"# greenloc deployment description, schema version "
                                      f"{SCHEMA_VERSION}")
    assert "[[locations]]" in out.read_text()
    # no temporary file left beside it
    assert sorted(p.name for p in out.parent.iterdir()) == ["copy.toml"]


def test_built_in_python_obeys_the_same_rules() -> None:
    d = Deployment(name="py", locations=("a", "b"), coords_m=np.zeros((2, 3)),
                   ap_names=("ap",), oracles=(Oracle("cam", "hard", ("a",)),))
    assert d.house.oracle_locations == {"cam": "a"}
    assert d.floors == ("", "") and d.ap_positions_m == (None,)
    with pytest.raises(GreenlocError, match=r"deployment 'py': \[\[oracles\]\] 'cam': covers "
                                            r"unknown location\(s\) 'c'"):
        Deployment(name="py", locations=("a", "b"), coords_m=np.zeros((2, 3)),
                   ap_names=("ap",), oracles=(Oracle("cam", "hard", ("c",)),))
    with pytest.raises(GreenlocError, match=r"coords_m must be finite with shape \(2, 3\)"):
        Deployment(name="py", locations=("a", "b"), coords_m=np.zeros((2, 2)), ap_names=("ap",))


def edit(old: str, new: str, count: int = 1) -> str:
    assert old in TOML, old
    return TOML.replace(old, new, count)


# (case id, file text, regexes the message must match)
BAD: list[tuple[str, str, list[str]]] = [
    ("unknown schema version", edit("schema_version = 1", "schema_version = 2"),
     [r"line 1: schema_version 2 is not known to this greenloc \(it reads 1\)"]),
    ("schema version as text", edit("schema_version = 1", 'schema_version = "1"'),
     [r"schema_version '1' is not known"]),
    ("no schema version", edit("schema_version = 1\n", ""), [r"no schema_version"]),
    ("no name", edit('name = "flat"\n', ""), [r"no name"]),
    ("not TOML", edit("[timing]", "[timing"), [r"not valid TOML"]),
    ("duplicate location", edit('name = "living"', 'name = "kitchen"'),
     [r"line 16: \[\[locations\]\] entry 2: name 'kitchen' is used twice "
      r"\(also by line 9: \[\[locations\]\] entry 1\)"]),
    ("duplicate access point", edit('name = "ap2"', 'name = "ap1"'),
     [r"line 34: \[\[access_points\]\] entry 2: name 'ap1' is used twice"]),
    ("duplicate oracle", edit('name = "pir:downstairs"', 'name = "camera:kitchen"'),
     [r"\[\[oracles\]\] entry 2: name 'camera:kitchen' is used twice"]),
    ("oracle covers an unknown location", edit('covers = ["living", "kitchen"]',
                                               'covers = ["living", "cellar"]'),
     [r"line 47: \[\[oracles\]\] 'pir:downstairs': covers unknown location\(s\) 'cellar'; "
      r"locations: kitchen, living, bedroom"]),
    ("hard oracle covering two locations", edit('covers = ["kitchen"]',
                                                'covers = ["kitchen", "living"]'),
     [r"line 39: \[\[oracles\]\] 'camera:kitchen': a hard oracle labels a window with one "
      r"location, but this one covers 2"]),
    ("oracle covering nothing", edit('covers = ["kitchen"]', "covers = []"),
     [r"covers must list at least one location"]),
    ("location twice in covers", edit('covers = ["living", "kitchen"]',
                                      'covers = ["living", "living"]'),
     [r"covers lists a location twice"]),
    ("unknown kind", edit('kind = "weak"', 'kind = "soft"'),
     [r"line 46: \[\[oracles\]\] 'pir:downstairs': kind must be one of 'hard', 'weak'"]),
    ("negative power", edit("standby_w = 0.4", "standby_w = -0.4"),
     [r"line 41: \[\[oracles\]\] 'camera:kitchen': standby_w must be >= 0"]),
    ("unknown key in a location", edit("z = 1\n", "zz = 1\n"),
     [r"line 12: \[\[locations\]\] 'kitchen': unknown key\(s\) 'zz'; valid keys: "
      r"name, x, y, z, floor"]),
    ("missing coordinate", edit("z = 1\n", ""), [r"\[\[locations\]\] 'kitchen': missing key 'z'"]),
    ("coordinate not a number", edit("x = 4.0", 'x = "four"'),
     [r"line 17: \[\[locations\]\] 'living': x \(metres\) must be a finite number"]),
    ("coordinate a boolean", edit("x = 4.0", "x = true"), [r"must be a finite number"]),
    ("AP position of two numbers", edit("[0.0, 0.0, 2.0]", "[0.0, 2.0]"),
     [r"line 31: \[\[access_points\]\] 'ap1': position must be \[x, y, z\]"]),
    ("name with a comma", edit('name = "ap2"', 'name = "ap,2"'),
     [r"must not start or end with spaces nor hold a comma"]),
    ("AP named t", edit('name = "ap2"', 'name = "t"'), [r"'t' cannot name an access point"]),
    ("no location", "schema_version = 1\nname = 'x'\n[[access_points]]\nname = 'a'\n",
     [r"no \[\[locations\]\] entry"]),
    ("no access point",
     "schema_version = 1\nname = 'x'\n[[locations]]\nname = 'a'\nx = 0\ny = 0\nz = 0\n",
     [r"no \[\[access_points\]\] entry"]),
    ("unknown top-level table", TOML + "[extras]\na = 1\n",
     [r"line 57: unknown key\(s\) 'extras'"]),
    ("timing not a table", edit("[timing]\nwindow_seconds = 0.5\nplay_seconds = 30\n",
                                "timing = 3\n"), [r"timing must be a table"]),
    ("live not a table",
     TOML[:TOML.index("[live]")].replace('name = "flat"\n', 'name = "flat"\nlive = "mqtt"\n'),
     [r"live must be a table \(\[live\]\), got str"]),
    ("play not a whole number of windows", edit("play_seconds = 30", "play_seconds = 30.2"),
     [r"line 4: \[timing\]: play_seconds 30.2 is not a whole number of windows of 0.5 s "
      r"\(60.4 windows\)"]),
    ("play shorter than a window", edit("play_seconds = 30", "play_seconds = 0.25"),
     [r"\[timing\]: play_seconds 0.25 is not a whole number of windows of 0.5 s \(0.5 "
      r"windows; a play needs at least one\)"]),
    ("unknown sensor type", edit('kind = "weak"', 'kind = "weak"\nsensor = "lidar"'),
     [r"line 47: \[\[oracles\]\] 'pir:downstairs': sensor must be one of 'camera', 'pir', "
      r"'door' \(the physical sensor type\), got 'lidar'"]),
    ("sensor type not a string", edit('kind = "weak"', 'kind = "weak"\nsensor = 3'),
     [r"\[\[oracles\]\] 'pir:downstairs': sensor must be one of .* got 3"]),
    ("empty sensor type", edit('kind = "weak"', 'kind = "weak"\nsensor = ""'),
     [r"sensor must be one of .* got ''"]),
    ("window of zero seconds", edit("window_seconds = 0.5", "window_seconds = 0"),
     [r"window_seconds must be in \[0.1, 600\], got 0.0"]),
]


def _actuator(line: str, *, where: str = "switch_on_j = 2.0\n") -> str:
    """TOML with ``line`` added after ``where`` (in the camera's entry by default)."""
    return edit(where, f"{where}{line}\n")


_IN_ORACLE = r": line \d+: \[\[oracles\]\] "
BAD_ACTUATORS: list[tuple[str, str, list[str]]] = [
    ("frigate for a pir", _actuator('actuator = "frigate_detect"',
                                    where='covers = ["living", "kitchen"]\n'),
     [_IN_ORACLE, r"'pir:downstairs': .*'frigate_detect' switches a Frigate camera; this "
      r"oracle is a weak pir"]),
    ("keys on a frigate actuator",
     _actuator('actuator = { type = "frigate_detect", payload_on = "ON" }'),
     [_IN_ORACLE, r"actuator 'frigate_detect' takes no other key"]),
    ("a type that is no name", _actuator('actuator = { type = 3 }'),
     [_IN_ORACLE, r"actuator needs a type \(a name\)"]),
    ("a door contact on a plug",
     _actuator('sensor = "door"\nactuator = { type = "tasmota", device = "p" }',
               where='covers = ["living", "kitchen"]\n'),
     [_IN_ORACLE, r"a door contact runs on its battery"]),
    ("a misspelt plug", _actuator('actuator = "relay"'),
     [_IN_ORACLE, r"actuator type must be one of .*\(or a switch preset 'tasmota', "
      r"'zigbee2mqtt'\), got 'relay'"]),
    ("a misspelt plug's table", _actuator('actuator = { type = "relay", device = "p" }'),
     [_IN_ORACLE, r"\(or a switch preset 'tasmota', 'zigbee2mqtt'\), got 'relay'"]),
]
"""The format's rules of an actuator (a switch's name among them, so that every command
refuses a misspelt plug), read through the same test as :data:`BAD`; a switch's own keys
are checked by the live service (tests/live/test_switches.py), with the same prefix."""


@pytest.mark.parametrize(("text", "patterns"), [pytest.param(t, p, id=i) for i, t, p in
                                                [*BAD, *BAD_ACTUATORS]])
def test_bad_deployment_names_file_line_and_problem(tmp_path: Path, text: str,
                                                    patterns: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(GreenlocError) as info:
        read_deployment(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert "\n" not in message
    for pattern in patterns:
        assert re.search(pattern, message), f"{pattern!r} not in {message!r}"


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(GreenlocError, match=r"deployment\.toml: file not found"):
        read_deployment(tmp_path)


# ----------------------------------------------------------------------------- sensor types


def test_an_oracle_defaults_its_sensor_type_by_kind(tmp_path: Path) -> None:
    cam, pir = read_deployment(write(tmp_path)).oracles
    assert (cam.sensor, pir.sensor) == ("camera", "pir")
    assert Oracle("c", "hard", ("a",)) == Oracle("c", "hard", ("a",), sensor="camera")
    assert SENSOR_TYPES == ("camera", "pir", "door")


DOOR = TOML.replace("[controller]", """[[oracles]]
name = "door:front"
kind = "weak"
sensor = "door"
covers = ["living"]

[controller]""")


def test_a_door_contact_oracle_parses_and_round_trips(tmp_path: Path) -> None:
    d = read_deployment(write(tmp_path, DOOR))
    door = d.oracle("door:front")
    assert door == Oracle("door:front", "weak", ("living",), sensor="door")
    assert d.weak_oracles[-1] is door and "door:front" not in d.house.oracle_locations
    out = write_deployment(d, tmp_path / "out.toml")
    assert 'sensor = "door"' in out.read_text()
    again = read_deployment(out)
    assert again.to_dict() == d.to_dict() and again.oracle("door:front") == door


def test_the_writer_writes_every_sensor_type(tmp_path: Path) -> None:
    text = deployment_toml(read_deployment(write(tmp_path)))
    block = text[text.index('name = "camera:kitchen"'):]
    assert block.splitlines()[1:3] == ['kind = "hard"', 'sensor = "camera"']
    assert 'sensor = "pir"' in text


def _one_room(*oracles: Oracle) -> Deployment:
    """A deployment ``x`` built in Python: one location ``a``, one access point."""
    return Deployment(name="x", locations=("a",), coords_m=np.zeros((1, 3)), ap_names=("ap",),
                      oracles=oracles)


def test_an_oracle_built_in_python_is_checked_too() -> None:
    with pytest.raises(GreenlocError,
                       match=r"deployment 'x': \[\[oracles\]\] 'door': sensor must be one of"):
        _one_room(Oracle("door", "weak", ("a",), sensor="reed"))


# ----------------------------------------------------------------------------- play length


def test_play_windows_is_the_one_play_length_rule() -> None:
    assert play_windows(60.0, 1.0) == 60
    assert play_windows(6.0, 0.1) == 60          # 6 / 0.1 = 59.99999999999999
    assert play_windows(600, 0.1) == 6000 and play_windows(1.0, 1.0) == 1
    assert play_windows(np.float64(30.0), np.int64(2)) == 15
    with pytest.raises(GreenlocError) as info:
        play_windows(61.5, 1.0)
    assert str(info.value) == ("play_seconds 61.5 is not a whole number of windows of 1.0 s "
                               "(61.5 windows)")
    with pytest.raises(GreenlocError, match=r"\(0.5 windows; a play needs at least one\)"):
        play_windows(0.5, 1.0)
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "60"):
        with pytest.raises(GreenlocError, match="must be a number of seconds > 0"):
            play_windows(bad, 1.0)  # type: ignore[arg-type]
    assert Timing(0.5, 30.0).play_windows == play_windows(30.0, 0.5)
    with pytest.raises(GreenlocError, match=r"^timing: play_seconds 61.5 is not a whole"):
        Timing(1.0, 61.5)


# ----------------------------------------------------------------------------- actuators

PLUGS = TOML.replace('''switch_on_j = 2.0
''', '''switch_on_j = 2.0
actuator = { type = "tasmota", device = "plug_kitchen" }
''').replace('''covers = ["living", "kitchen"]
''', '''covers = ["living", "kitchen"]
actuator = { type = "zigbee2mqtt", device = "plug_pir" }
''')


def test_an_oracle_names_its_actuator_and_a_switch_is_kept_as_written(tmp_path: Path) -> None:
    """The format carries what switches an oracle; a switch's table is the live service's
    (greenloc.live.switches expands it) and is written back as it was read."""
    d = read_deployment(write(tmp_path))
    assert [(o.actuator, o.switch) for o in d.oracles] == [("frigate_detect", None),
                                                           ("never", None)]
    cam, pir = read_deployment(write(tmp_path, PLUGS)).oracles
    assert (cam.actuator, cam.switch) == ("switch", {"type": "tasmota", "device": "plug_kitchen"})
    assert (pir.actuator, pir.switch) == ("switch", {"type": "zigbee2mqtt", "device": "plug_pir"})
    assert cam.actuator_type == "switch"
    for text in (PLUGS, TOML.replace("switch_on_j = 2.0\n",
                                     'switch_on_j = 2.0\nactuator = "frigate_camera"\n')):
        d = read_deployment(write(tmp_path, text))
        again = read_deployment(write_deployment(d, tmp_path / "out.toml"))
        assert again.oracles == d.oracles
    assert "actuator" not in deployment_toml(read_deployment(write(tmp_path)))  # defaults


def test_an_actuator_is_what_energy_reads_and_a_switch_comes_with_its_table() -> None:
    with pytest.raises(GreenlocError, match="actuator type must be one of 'frigate_detect'"):
        _one_room(Oracle("cam", "hard", ("a",), actuator="relay"))
    # a misspelt plug is no plug: refused by the format, so run and fit refuse it too
    for switch in ("relay", {"type": "relay", "device": "p"}):
        with pytest.raises(GreenlocError, match=r"\(or a switch preset 'tasmota', "
                                                r"'zigbee2mqtt'\), got 'relay'"):
            _one_room(Oracle("cam", "hard", ("a",), actuator="switch", switch=switch))
    with pytest.raises(GreenlocError, match=r"a switch \(and only a switch\) is described"):
        _one_room(Oracle("cam", "hard", ("a",), actuator="switch"))
    with pytest.raises(GreenlocError, match=r"a switch \(and only a switch\) is described"):
        _one_room(Oracle("cam", "hard", ("a",), actuator="never",
                         switch={"type": "tasmota", "device": "p"}))


def test_a_door_contact_is_never_switched() -> None:
    with pytest.raises(GreenlocError, match="a door contact runs on its battery"):
        _one_room(Oracle("door", "weak", ("a",), sensor="door", actuator="switch",
                         switch={"type": "tasmota", "device": "p"}))
