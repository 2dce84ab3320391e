"""A recording's corrections.csv: the windows each correction overlaps, the hard
labels they give (over a camera's, for the fit), the stream's plays carrying them apart
from the cameras' labels, writing and reading back, and bad input refused naming the
file and line."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.home.folder import (
    CORRECTIONS_FILE,
    read_recording,
    read_tables,
    write_recording,
)
from greenloc.home.stream import SequenceStream, StreamSequence
from greenloc.observations import NO_LABEL
from tests.home.test_folder import DEPLOYMENT, H, K, L, write

CORRECTIONS = (
    "start,end,location\n"
    "4.2,5.0,hall\n"        # line 2: windows 4 (and not 5: it ends on its edge)
    "0.5,0.5,living\n"      # line 3: an instant, window 0 (rows in any order)
    "1.2,2.7,hall\n"        # line 4: windows 1 and 2
)


def test_corrections_label_the_windows_they_overlap(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec", {CORRECTIONS_FILE: CORRECTIONS}), DEPLOYMENT)
    np.testing.assert_array_equal(rec.corrections, [L, H, H, NO_LABEL, H, NO_LABEL])
    # the cameras say kitchen in window 0, a tie in window 1; a correction wins over both
    np.testing.assert_array_equal(rec.oracle_states(), [K, NO_LABEL, NO_LABEL, NO_LABEL,
                                                        NO_LABEL, NO_LABEL])
    np.testing.assert_array_equal(rec.hard_states(), [L, H, H, NO_LABEL, H, NO_LABEL])
    # the labels are not changed by corrections
    np.testing.assert_array_equal(rec.labels, [K, K, L, L, NO_LABEL, H])


def test_the_streams_plays_carry_the_corrections_apart(tmp_path: Path) -> None:
    """The stream keeps the cameras' labels as they are and hands each play its
    corrections as their own input (the one step decides how they are learned)."""
    rec = read_recording(write(tmp_path / "rec", {CORRECTIONS_FILE: CORRECTIONS}), DEPLOYMENT)
    seq = StreamSequence.from_recording(rec)
    np.testing.assert_array_equal(seq.oracle_states, rec.oracle_states())
    assert seq.corrections is not None
    np.testing.assert_array_equal(seq.corrections, rec.corrections)
    stream = SequenceStream([seq], 3, DEPLOYMENT.coords_m)
    for i, (start, stop) in enumerate([(0, 3), (3, 6)]):
        play = stream.play(i)
        np.testing.assert_array_equal(play.oracle_states, rec.oracle_states()[start:stop])
        assert play.corrected_states is not None
        np.testing.assert_array_equal(play.corrected_states, rec.corrections[start:stop])
    plain = StreamSequence.from_recording(read_recording(write(tmp_path / "p"), DEPLOYMENT))
    assert plain.corrections is None
    assert SequenceStream([plain], 3, DEPLOYMENT.coords_m).play(0).corrected_states is None
    with pytest.raises(GreenlocError, match="corrections must have shape"):
        StreamSequence(seq.name, seq.rss_dbm, seq.labels, seq.oracle_states, seq.weak_states,
                       corrections=seq.labels[:2])


def test_no_corrections_file_is_no_correction(tmp_path: Path) -> None:
    rec = read_recording(write(tmp_path / "rec"), DEPLOYMENT)
    assert (rec.corrections == NO_LABEL).all()
    np.testing.assert_array_equal(rec.hard_states(), rec.oracle_states())
    header_only = read_recording(write(tmp_path / "h", {CORRECTIONS_FILE: "start,end,location\n"}),
                                 DEPLOYMENT)
    assert (header_only.corrections == NO_LABEL).all()


def test_corrections_are_written_and_read_back(tmp_path: Path) -> None:
    tables = read_tables(write(tmp_path / "rec", {CORRECTIONS_FILE: CORRECTIONS}))
    out = write_recording(tables, tmp_path / "copy")
    again = read_tables(out)
    assert again.corrections is not None and tables.corrections is not None
    np.testing.assert_array_equal(again.corrections.start_s, tables.corrections.start_s)
    np.testing.assert_array_equal(again.corrections.location, tables.corrections.location)
    # tables without corrections remove a corrections.csv left from an earlier write
    no_fix = read_tables(write(tmp_path / "plain"))
    write_recording(no_fix, out)
    assert not (out / CORRECTIONS_FILE).exists()


@pytest.mark.parametrize(("text", "pattern"), [
    ("start,end,location\n1,2,garage\n",
     r"corrections\.csv: line 2: unknown location 'garage'; valid locations: kitchen, living, "
     r"hall"),
    ("start,end,location\n1,2,\n", r"corrections\.csv: line 2: empty location"),
    ("start,end,location\n1,2,hall\n3,2.5,living\n",
     r"corrections\.csv: line 3: timestamps go backwards: interval start 3\.0 > end 2\.5"),
    ("start,end,location\n3,4,hall\n1,3.5,living\n",
     r"corrections\.csv: line 2: interval \[3\.0, 4\.0\] overlaps \[1\.0, 3\.5\] "
     r"\(.*corrections\.csv: line 3\): corrections \(one person, one place"),
    ("start,end,location\n1000,1001,hall\n",
     r"corrections\.csv: line 2: the correction \[1000\.0, 1001\.0\] s lies outside the "
     r"recording's windows \[0\.0, 6\.0\) s"),
    ("start,end,location,who\n1,2,hall,me\n", r"corrections\.csv: line 1: unknown column\(s\) "
                                              r"'who'"),
    ("start,end,location\nx,2,hall\n", r"corrections\.csv: line 2"),
])
def test_bad_corrections_are_refused_naming_the_line(tmp_path: Path, text: str,
                                                     pattern: str) -> None:
    folder = write(tmp_path / "rec", {CORRECTIONS_FILE: text})
    with pytest.raises(GreenlocError) as info:
        read_recording(folder, DEPLOYMENT)
    message = str(info.value)
    assert "\n" not in message
    assert re.search(pattern, message), message


def test_a_folder_in_place_of_the_file_is_refused(tmp_path: Path) -> None:
    folder = write(tmp_path / "rec")
    (folder / CORRECTIONS_FILE).mkdir()
    with pytest.raises(GreenlocError, match=r"corrections\.csv: not a file \(the user's "
                                            r"corrections\)"):
        read_recording(folder, DEPLOYMENT)
