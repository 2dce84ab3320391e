"""Recording: construction checks, combining sensors, slicing."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from greenloc.errors import GreenlocError
from greenloc.home.recording import House, Recording

HOUSE = House(name="tiny", locations=("a", "b", "c"),
              centroids_m=np.array([[0.0, 0, 0], [1, 0, 0], [0, 2, 0]]),
              oracle_locations={"camera:a": "a", "camera:b": "b"})


def make(w: int = 4, **kw: Any) -> Recording:
    args: dict[str, Any] = dict(
        name="s", ap_names=("ap1", "ap2"), window_s=1.0, window_start_s=np.arange(w, dtype=float),
        rss_dbm=np.full((w, 2), -60.0), labels=np.zeros(w, dtype=np.int64),
        oracle_labels={}, weak_labels={}, house=HOUSE)
    args.update(kw)
    return Recording(**args)


def test_oracle_states_more_frames_wins_tie_gives_minus_one() -> None:
    rec = make(oracle_labels={"camera:a": np.array([0, 0, -1, 0]),
                              "camera:b": np.array([1, 1, 1, -1])},
               oracle_frames={"camera:a": np.array([3, 2, 0, 1]),
                              "camera:b": np.array([1, 2, 5, 0])})
    np.testing.assert_array_equal(rec.oracle_states(), [0, -1, 1, 0])


def test_oracle_states_without_frame_counts() -> None:
    rec = make(oracle_labels={"camera:a": np.array([0, 0, -1, -1]),
                              "camera:b": np.array([-1, 1, 1, -1])})
    np.testing.assert_array_equal(rec.oracle_states(), [0, -1, 1, -1])
    assert (make().oracle_states() == -1).all()


def test_weak_states_longest_active_wins() -> None:
    rec = make(weak_labels={"pir:a": np.array([0, 0, -1, 0]), "pir:c": np.array([2, 2, -1, -1])},
               weak_active_s={"pir:a": np.array([0.2, 1.0, 0, 0.0]),
                              "pir:c": np.array([0.5, 1.0, 0, 0])})
    np.testing.assert_array_equal(rec.weak_states(), [2, -1, -1, 0])


def test_two_cameras_reporting_the_same_room_is_no_conflict() -> None:
    rec = make(oracle_labels={"camera:a": np.array([1, -1, -1, -1]),
                              "camera:b": np.array([1, -1, -1, -1])})
    np.testing.assert_array_equal(rec.oracle_states(), [1, -1, -1, -1])


@pytest.mark.parametrize(("kw", "match"), [
    ({"rss_dbm": np.zeros((4, 3))}, "3 columns but 2 AP names"),
    ({"rss_dbm": np.zeros(4)}, r"\(W, M\)"),
    ({"labels": np.zeros(3, dtype=np.int64)}, r"labels must have shape \(4,\)"),
    ({"labels": np.array([0, 1, 2, 3])}, "holds 3, not a location index"),
    ({"labels": np.zeros(4)}, "integer"),
    ({"oracle_labels": {"camera:a": np.zeros(5, dtype=np.int64)}}, "oracle_labels"),
    ({"window_s": 0.0}, "window_s"),
    ({"window_start_s": np.zeros(2)}, "window_start_s"),
    ({"oracle_frames": {"camera:a": np.zeros(2)}}, "oracle_frames"),
])
def test_recording_validation(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(GreenlocError, match=match):
        make(**kw)
