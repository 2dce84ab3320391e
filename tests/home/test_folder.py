"""Recording folders: the windowing rules, writing and reading back, and bad input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.home.deployment import Deployment, Oracle, Timing
from greenloc.home.folder import (
    Intervals,
    RecordingTables,
    RssTable,
    list_recordings,
    read_recording,
    read_tables,
    window_tables,
    write_recording,
)

DEPLOYMENT = Deployment(
    name="flat", locations=("kitchen", "living", "hall"),
    coords_m=np.array([[0.0, 0, 1], [4, 0, 1], [2, 3, 1]]),
    ap_names=("ap1", "ap2", "ap3"),
    oracles=(Oracle("camera:kitchen", "hard", ("kitchen",)),
             Oracle("camera:living", "hard", ("living",)),
             Oracle("pir:living", "weak", ("living",)),
             Oracle("pir:ground", "weak", ("hall", "kitchen"))))

# 1 s windows from 0 (first packet 0.2 s) to the one holding 5.5 s: 6 windows.
FILES: dict[str, str] = {
    "rss.csv": (
        "t,ap1,ap2\n"           # ap3 absent from this recording
        "0.2,-60,-70\n"         # line 2, window 0
        "0.7,-62,\n"            # line 3, window 0
        "1.5,,-71\n"            # line 4, window 1
        "3.25,-50.5,-80\n"      # line 5, window 3
        "3.25,-51.5,\n"         # line 6, window 3 (same time: fine)
        "5.5,-40,-90\n"         # line 7, window 5
    ),
    "oracles.csv": (
        "sensor,start,end,location\n"
        "camera:kitchen,0.1,0.1,\n"         # frames: window 0 twice
        "camera:kitchen,0.3,0.3,kitchen\n"
        "camera:living,0.9,1.2,\n"          # windows 0 and 1
        "camera:kitchen,1.1,1.1,\n"         # window 1: one frame each -> tie
        "pir:living,2.5,4.0,\n"             # windows 2, 3 (1 s), not 4
        "pir:ground,0.0,0.4,hall\n"         # window 0: hall 0.4 s
        "pir:ground,0.5,0.6,kitchen\n"      # window 0: kitchen 0.1 s -> hall
        "pir:ground,4.5,4.5,kitchen\n"      # window 4: zero length
    ),
    "labels.csv": (
        "start,end,location\n"
        "0,2.5,kitchen\n"       # windows 0, 1 (centres 0.5, 1.5)
        "2.5,4.2,living\n"      # windows 2, 3
        "4.6,9,hall\n"          # window 5; window 4 (centre 4.5) unlabelled
    ),
}
K, L, H = range(3)


def write(folder: Path, files: dict[str, str | None] | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in {**FILES, **(files or {})}.items():
        if text is None:
            (folder / name).unlink(missing_ok=True)
        else:
            (folder / name).write_text(text)
    return folder


def test_windows_from_the_first_packet_floored_to_the_grid(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec"), DEPLOYMENT)
    assert rec.name == "rec"
    assert rec.window_s == 1.0 and rec.n_windows == 6
    np.testing.assert_array_equal(rec.window_start_s, np.arange(6.0))
    assert rec.ap_names == ("ap1", "ap2", "ap3")
    assert rec.camera_remap == {} and rec.camera_audit is None


def test_rss_is_the_mean_per_ap_per_window(tmp_path: Path) -> None:
    rss = read_recording(write(tmp_path / "rec"), DEPLOYMENT).rss_dbm
    expected = np.full((6, 3), np.nan)
    expected[0, :2] = [-61, -70]
    expected[1, 1] = -71
    expected[3, :2] = [-51, -80]
    expected[5, :2] = [-40, -90]
    np.testing.assert_array_equal(rss, expected)  # an AP absent from the file: all NaN


def test_labels_by_window_centre(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec"), DEPLOYMENT)
    np.testing.assert_array_equal(rec.labels, [K, K, L, L, -1, H])


def test_hard_oracles_count_their_detections(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec"), DEPLOYMENT)
    np.testing.assert_array_equal(rec.oracle_frames["camera:kitchen"], [2, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(rec.oracle_frames["camera:living"], [1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(rec.oracle_labels["camera:kitchen"], [K, K, -1, -1, -1, -1])
    # window 0: 2 kitchen frames beat 1 living; window 1: a tie between rooms gives -1
    np.testing.assert_array_equal(rec.oracle_states(), [K, -1, -1, -1, -1, -1])


def test_weak_oracles_and_their_active_seconds(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec"), DEPLOYMENT)
    np.testing.assert_array_equal(rec.weak_labels["pir:living"], [-1, -1, L, L, -1, -1])
    np.testing.assert_allclose(rec.weak_active_s["pir:living"], [0, 0, 0.5, 1.0, 0, 0])
    # a PIR covering two locations reports the one active longest in the window
    np.testing.assert_array_equal(rec.weak_labels["pir:ground"], [H, -1, -1, -1, K, -1])
    np.testing.assert_allclose(rec.weak_active_s["pir:ground"], [0.5, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(rec.weak_states(), [H, -1, L, L, K, -1])


def test_other_window_length(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec"), DEPLOYMENT, window_s=2.0)
    assert rec.n_windows == 3
    np.testing.assert_array_equal(rec.rss_dbm[0, :2], [-61, -70.5])
    np.testing.assert_array_equal(rec.labels, [K, L, H])  # centres 1, 3, 5
    slow = Deployment(name="flat", locations=DEPLOYMENT.locations, coords_m=DEPLOYMENT.coords_m,
                      ap_names=DEPLOYMENT.ap_names, oracles=DEPLOYMENT.oracles,
                      timing=Timing(window_seconds=2.0, play_seconds=60.0))
    assert read_recording(tmp_path / "rec", slow).n_windows == 3  # the deployment's window


def test_span_from_recording_toml(tmp_path: Path) -> None:
    folder = write(tmp_path / "rec", {"recording.toml": "start = -0.5\nend = 7.0\n"})
    rec = read_recording(folder, DEPLOYMENT)
    np.testing.assert_array_equal(rec.window_start_s, np.arange(-0.5, 7.0, 1.0))
    np.testing.assert_array_equal(rec.rss_dbm[0, :2], [-60, -70])  # [-0.5, 0.5)
    (folder / "recording.toml").write_text("start = 1.0\n")  # readings before it are dropped
    rec = read_recording(folder, DEPLOYMENT)
    assert rec.window_start_s[0] == 1.0 and rec.n_windows == 5
    np.testing.assert_array_equal(rec.rss_dbm[0, :2], [np.nan, -71])


def test_first_packet_off_the_grid_of_a_short_window(tmp_path: Path) -> None:
    files = {"rss.csv": "t,ap1\n0.3,-60\n0.35,-61\n", "oracles.csv": "sensor,start,end\n",
             "labels.csv": None}
    rec = read_recording(write(tmp_path / "rec", files), DEPLOYMENT, window_s=0.1)
    assert rec.window_start_s[0] <= 0.3 < rec.window_start_s[0] + 0.1
    assert np.isfinite(rec.rss_dbm[0, 0])


def test_write_then_read_gives_the_same_tables(tmp_path: Path) -> None:
    src = write(tmp_path / "rec", {"recording.toml": "start = 0.0\nend = 6.0\n"})
    tables = read_tables(src)
    out = write_recording(tables, tmp_path / "copy" / "rec")
    assert sorted(p.name for p in out.iterdir()) == ["labels.csv", "oracles.csv", "recording.toml",
                                                     "rss.csv"]
    again = read_tables(out)
    np.testing.assert_array_equal(again.rss.t_s, tables.rss.t_s)
    np.testing.assert_array_equal(again.rss.rss_dbm, tables.rss.rss_dbm)
    assert again.rss.ap_names == tables.rss.ap_names
    for a, b in ((again.oracles, tables.oracles), (again.labels, tables.labels)):
        assert a is not None and b is not None
        np.testing.assert_array_equal(a.start_s, b.start_s)
        np.testing.assert_array_equal(a.end_s, b.end_s)
        np.testing.assert_array_equal(a.location, b.location)
    assert (again.start_s, again.end_s) == (0.0, 6.0)
    first, second = (read_recording(p, DEPLOYMENT) for p in (src, out))
    np.testing.assert_array_equal(first.rss_dbm, second.rss_dbm)
    np.testing.assert_array_equal(first.weak_states(), second.weak_states())
    # a rewrite without labels and span removes the old files
    write_recording(RecordingTables(name="rec", rss=tables.rss, oracles=tables.oracles), out)
    assert sorted(p.name for p in out.iterdir()) == ["oracles.csv", "rss.csv"]


def test_numbers_are_written_exactly(tmp_path: Path) -> None:
    t = np.array([0.1, 1 / 3, 2.0, 1e-7 + 5, 1823.9170000000001])
    rss = RssTable(t_s=t, rss_dbm=np.array([[-60.0], [np.nan], [-70.25], [-1e-3], [-93.0]]),
                   ap_names=("ap1",))
    tables = RecordingTables(name="x", rss=rss, oracles=Intervals(
        np.zeros(0), np.zeros(0), np.zeros(0, dtype=str), sensor=np.zeros(0, dtype=str)))
    folder = write_recording(tables, tmp_path / "x")
    assert (folder / "rss.csv").read_text().splitlines()[1:4] == ["0.1,-60", "0.3333333333333333,",
                                                                  "2,-70.25"]
    back = read_tables(folder)
    np.testing.assert_array_equal(back.rss.t_s, t)
    np.testing.assert_array_equal(back.rss.rss_dbm, rss.rss_dbm)


def test_tables_built_in_python(tmp_path: Path) -> None:
    tables = RecordingTables(
        name="py", rss=RssTable(np.array([0.5, 1.5]), np.array([[-60.0], [-61.0]]), ("ap2",)),
        oracles=Intervals(np.array([0.2]), np.array([0.3]), np.array([""]),
                          sensor=np.array(["camera:living"])),
        labels=Intervals(np.array([0.0]), np.array([2.0]), np.array(["living"])))
    rec = window_tables(tables, DEPLOYMENT, require_labels=True)
    np.testing.assert_array_equal(rec.rss_dbm[:, 1], [-60, -61])
    np.testing.assert_array_equal(rec.oracle_states(), [L, -1])
    bad = RecordingTables(name="py", rss=tables.rss, oracles=Intervals(
        np.array([0.2]), np.array([0.3]), np.array([""]), sensor=np.array(["camera:attic"])))
    with pytest.raises(GreenlocError, match=r"^oracles\.csv: line 2: unknown sensor "
                                            r"'camera:attic'"):
        window_tables(bad, DEPLOYMENT)


def test_list_recordings(tmp_path: Path) -> None:
    write(tmp_path / "b")
    write(tmp_path / "a")
    (tmp_path / "notes").mkdir()
    assert list_recordings(tmp_path) == [tmp_path / "a", tmp_path / "b"]
    assert list_recordings(tmp_path / "a") == [tmp_path / "a"]
    with pytest.raises(GreenlocError, match="no recording folder"):
        list_recordings(tmp_path / "notes")


def replace_line(text: str, lineno: int, new: str | None) -> str:
    """Replace (or drop, with None) the 1-based line ``lineno`` of ``text``."""
    lines = text.splitlines(keepends=True)
    if new is None:
        del lines[lineno - 1]
    else:
        lines[lineno - 1] = new + "\n"
    return "".join(lines)


RSS, ORA, LAB = FILES["rss.csv"], FILES["oracles.csv"], FILES["labels.csv"]

# (case id, files override, read_recording keywords, regexes the message must match)
BAD: list[tuple[str, dict[str, str | None], dict[str, object], list[str]]] = [
    # missing files
    ("missing rss.csv", {"rss.csv": None}, {}, [r"rss\.csv: file not found"]),
    ("missing oracles.csv", {"oracles.csv": None}, {}, [r"oracles\.csv: file not found"]),
    ("missing labels.csv for training", {"labels.csv": None}, {"require_labels": True},
     [r"labels\.csv: file not found", "training data needs them"]),
    # empty recording, header-only labels for training
    ("empty recording", {"rss.csv": "t,ap1,ap2\n"}, {},
     [r"rss\.csv: no packets \(only a header\): an empty recording"]),
    ("empty file", {"rss.csv": ""}, {}, [r"rss\.csv: empty file"]),
    ("header-only labels for training", {"labels.csv": "start,end,location\n"},
     {"require_labels": True}, [r"labels\.csv: no labelled interval \(only a header\)"]),
    ("labels covering no window centre", {"labels.csv": "start,end,location\n0.6,0.9,hall\n"},
     {"require_labels": True}, [r"labels\.csv: no window's centre falls in a labelled"]),
    # unknown names
    ("unknown AP column", {"rss.csv": RSS.replace("t,ap1,ap2", "t,ap1,ap9")}, {},
     [r"rss\.csv: line 1: unknown access point column\(s\) 'ap9'; the deployment's access "
      r"points: ap1, ap2, ap3"]),
    ("no AP column", {"rss.csv": "t\n1\n"}, {}, [r"rss\.csv: line 1: no access point column"]),
    ("duplicate AP column", {"rss.csv": "t,ap1,ap1\n1,-60,-61\n"}, {},
     [r"rss\.csv: line 1: a column name appears twice"]),
    ("unknown sensor", {"oracles.csv": replace_line(ORA, 5, "pir:attic,1,2,")}, {},
     [r"oracles\.csv: line 5: unknown sensor 'pir:attic'; the deployment's oracles: "
      r"camera:kitchen, camera:living, pir:living, pir:ground"]),
    ("empty sensor", {"oracles.csv": replace_line(ORA, 5, ",1,2,")}, {},
     [r"oracles\.csv: line 5: an empty sensor name"]),
    ("unknown location in oracles", {"oracles.csv": replace_line(ORA, 7, "pir:ground,0,0.4,attic")},
     {}, [r"oracles\.csv: line 7: unknown location 'attic'; valid locations: kitchen, living, "
          r"hall"]),
    ("location the sensor does not cover",
     {"oracles.csv": replace_line(ORA, 3, "camera:kitchen,0.3,0.3,living")}, {},
     [r"oracles\.csv: line 3: camera:kitchen does not cover 'living' \(it covers kitchen\)"]),
    ("no location for a sensor covering two",
     {"oracles.csv": replace_line(ORA, 7, "pir:ground,0,0.4,")}, {},
     [r"oracles\.csv: line 7: no location for pir:ground, which covers hall, kitchen"]),
    ("unknown location in labels", {"labels.csv": replace_line(LAB, 3, "2.5,4.2,garage")}, {},
     [r"labels\.csv: line 3: unknown location 'garage'"]),
    ("empty location in labels", {"labels.csv": replace_line(LAB, 3, "2.5,4.2,")}, {},
     [r"labels\.csv: line 3: empty location"]),
    ("unknown column", {"oracles.csv": ORA.replace("location", "room")}, {},
     [r"oracles\.csv: line 1: unknown column\(s\) 'room'"]),
    ("missing column", {"labels.csv": "start,end\n0,1\n"}, {},
     [r"labels\.csv: missing column\(s\) location"]),
    # intervals
    ("inverted oracle interval", {"oracles.csv": replace_line(ORA, 6, "pir:living,4.0,2.5,")}, {},
     [r"oracles\.csv: line 6: timestamps go backwards: interval start 4.0 > end 2.5"]),
    ("inverted label interval", {"labels.csv": replace_line(LAB, 2, "2.5,0,kitchen")}, {},
     [r"labels\.csv: line 2: timestamps go backwards: interval start 2.5 > end 0.0"]),
    ("overlap within one sensor", {"oracles.csv": ORA + "pir:living,3.5,5,\n"}, {},
     [r"oracles\.csv: line 10: interval \[3.5, 5.0\] overlaps \[2.5, 4.0\] "
      r"\(.*oracles\.csv: line 6\): the detections of pir:living must not overlap"]),
    ("overlap within one sensor, rows out of order",
     {"oracles.csv": replace_line(ORA, 2, "camera:kitchen,1.0,1.5,")}, {},
     [r"oracles\.csv: line 5: interval \[1.1, 1.1\] overlaps \[1.0, 1.5\] "
      r"\(.*oracles\.csv: line 2\)"]),
    ("overlapping labels", {"labels.csv": replace_line(LAB, 3, "2.0,4.2,living")}, {},
     [r"labels\.csv: line 3: interval \[2.0, 4.2\] overlaps \[0.0, 2.5\].*location labels"]),
    ("labels not sorted", {"labels.csv": "start,end,location\n2.5,4,hall\n0,2.5,kitchen\n"}, {},
     [r"labels\.csv: line 3: timestamps go backwards: .*intervals must be sorted"]),
    # rss.csv values
    ("time going backwards", {"rss.csv": replace_line(RSS, 5, "1.4,-50.5,-80")}, {},
     [r"rss\.csv: line 5: timestamps go backwards: t = 1.4 after 1.5 \(line 4\)"]),
    ("RSS above 0 dBm", {"rss.csv": replace_line(RSS, 4, "1.5,,3")}, {},
     [r"rss\.csv: line 4: column ap2: 3.0 dBm is outside the physical range of RSS "
      r"\[-130, 0\] dBm"]),
    ("RSS below -130 dBm", {"rss.csv": replace_line(RSS, 6, "3.25,-131,")}, {},
     [r"rss\.csv: line 6: column ap1: -131.0 dBm is outside the physical range"]),
    ("RSS infinite", {"rss.csv": replace_line(RSS, 6, "3.25,-inf,")}, {},
     [r"rss\.csv: line 6: column ap1: -inf dBm is outside"]),
    ("no RSS at all", {"rss.csv": "t,ap1,ap2\n0.5,,\n1.5,,\n"}, {},
     [r"rss\.csv: no RSS at all: every value of ap1, ap2 is empty"]),
    ("no RSS in the span", {"recording.toml": "start = 100.0\nend = 110.0\n"}, {},
     [r"rss\.csv: no RSS at all within the recording's time span \[100.0, 110.0\] s"]),
    # non-numeric values
    ("non-numeric RSS", {"rss.csv": replace_line(RSS, 3, "0.7,-6z,")}, {},
     [r"rss\.csv: line 3: column ap1: '-6z' is not a number"]),
    ("non-numeric time", {"rss.csv": replace_line(RSS, 7, "5.5s,-40,-90")}, {},
     [r"rss\.csv: line 7: column t: '5.5s' is not a number"]),
    ("empty time", {"rss.csv": replace_line(RSS, 7, ",-40,-90")}, {},
     [r"rss\.csv: line 7: column t is empty"]),
    ("non-numeric interval", {"oracles.csv": replace_line(ORA, 4, "camera:living,0.9,soon,")}, {},
     [r"oracles\.csv: line 4: column end: 'soon' is not a number"]),
    ("empty interval end", {"labels.csv": replace_line(LAB, 4, "4.6,,hall")}, {},
     [r"labels\.csv: line 4: column end is empty"]),
    ("ragged row", {"oracles.csv": replace_line(ORA, 4, "camera:living,0.9")}, {},
     [r"oracles\.csv: line 4: 2 fields, expected 4"]),
    ("blank lines keep line numbers", {"rss.csv": replace_line(RSS, 3, "\n0.7,x,")}, {},
     [r"rss\.csv: line 4: column ap1: 'x' is not a number"]),
    # recording.toml
    ("span end before start", {"recording.toml": "start = 5\nend = 2\n"}, {},
     [r"recording\.toml: end \(2.0\) must be after start \(5.0\)"]),
    ("span unknown key", {"recording.toml": "begin = 5\n"}, {},
     [r"recording\.toml: unknown key\(s\) 'begin'"]),
    ("span not a number", {"recording.toml": "start = 'noon'\n"}, {},
     [r"recording\.toml: start must be a finite number"]),
    ("span not TOML", {"recording.toml": "start = \n"}, {}, [r"recording\.toml: not valid TOML"]),
    # parameters
    ("bad window length", {}, {"window_s": 0}, [r"window_s must be a positive number"]),
]


@pytest.mark.parametrize(("files", "kwargs", "patterns"),
                         [pytest.param(f, k, p, id=i) for i, f, k, p in BAD])
def test_bad_input_names_file_row_and_problem(tmp_path: Path, files: dict[str, str | None],
                                              kwargs: dict[str, object],
                                              patterns: list[str]) -> None:
    folder = write(tmp_path / "rec", files)
    with pytest.raises(GreenlocError) as info:
        read_recording(folder, DEPLOYMENT, **kwargs)  # type: ignore[arg-type]
    message = str(info.value)
    assert "\n" not in message
    for pattern in patterns:
        assert re.search(pattern, message), f"{pattern!r} not in {message!r}"


def test_messages_name_the_full_path(tmp_path: Path) -> None:
    folder = write(tmp_path / "rec", {"labels.csv": replace_line(LAB, 3, "2.5,4.2,garage")})
    with pytest.raises(GreenlocError, match=re.escape(f"{folder / 'labels.csv'}: line 3:")):
        read_recording(folder, DEPLOYMENT)


def test_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(GreenlocError, match="recording folder not found"):
        read_recording(tmp_path / "nope", DEPLOYMENT)


def test_header_only_labels_are_an_unlabelled_recording(tmp_path: Path) -> None:
    folder = write(tmp_path / "rec", {"labels.csv": "start,end,location\n"})
    rec = read_recording(folder, DEPLOYMENT)
    assert not rec.is_labelled
    rec = read_recording(write(tmp_path / "nolab", {"labels.csv": None}), DEPLOYMENT)
    assert not rec.is_labelled


def test_touching_intervals_and_repeated_frames_are_fine(tmp_path: Path) -> None:
    files = {"oracles.csv": "sensor,start,end\ncamera:kitchen,0.5,0.5\ncamera:kitchen,0.5,0.5\n"
                            "pir:living,1,2\npir:living,2,3\n",
             "labels.csv": "start,end,location\n0,2,kitchen\n2,6,living\n"}
    rec = read_recording(write(tmp_path / "rec", files), DEPLOYMENT)
    assert rec.oracle_frames["camera:kitchen"][0] == 2
    np.testing.assert_allclose(rec.weak_active_s["pir:living"][:3], [0, 1, 1])
