"""The bootstrap's rule: locations only weak oracles cover need a quarter of the
minimum, so a rarely visited motion-sensor room cannot hold the bootstrap for ever;
on SPHERE's recordings streamed as one it ends within the documented time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from greenloc.datasets.sphere import convert_sphere
from greenloc.home.deployment import read_deployment
from greenloc.localiser import FitSettings
from greenloc.localiser.bootstrap import (
    HARD_COVERED,
    MAX_SECONDS,
    NOT_COVERED,
    WEAK_COVERED,
    BootstrapEvidence,
    BootstrapRule,
    covered_locations,
)
from greenloc.offline.fit import read_recordings
from greenloc.offline.run import bootstrap_plays

ORACLES = [("camera:a", "hard", ("a",)), ("pir:a", "weak", ("a",)),
           ("pir:b", "weak", ("b",))]
LOCATIONS = ("a", "b", "c")


def test_coverage_levels() -> None:
    np.testing.assert_array_equal(covered_locations(ORACLES, LOCATIONS, FitSettings()),
                                  [HARD_COVERED, WEAK_COVERED, NOT_COVERED])
    np.testing.assert_array_equal(
        covered_locations(ORACLES, LOCATIONS, FitSettings(weak_model="none")),
        [HARD_COVERED, NOT_COVERED, NOT_COVERED])


def test_a_weak_only_room_needs_a_quarter_of_the_minimum() -> None:
    covered = covered_locations(ORACLES, LOCATIONS, FitSettings())
    rule = BootstrapRule(min_windows=120, max_seconds=1000.0)
    assert rule.weak_windows == 30
    np.testing.assert_array_equal(rule.required(covered), [120, 30, 0])
    # the PIR room short of the full minimum no longer holds it (it did before)
    assert rule.done(np.array([120, 30, 0]), covered, 10.0)
    assert not rule.done(np.array([120, 29, 0]), covered, 10.0)
    assert not rule.done(np.array([119, 500, 0]), covered, 10.0)
    np.testing.assert_array_equal(rule.short(np.array([119, 29, 0]), covered),
                                  [True, True, False])
    assert BootstrapRule(min_windows=1).weak_windows == 1
    assert BootstrapRule().max_seconds == MAX_SECONDS == 6 * 3600.0


@given(st.integers(1, 500), st.lists(st.integers(0, 1000), min_size=3, max_size=3),
       st.lists(st.integers(0, 50), min_size=3, max_size=3))
def test_more_evidence_never_undoes_the_rule(n: int, counts: list[int],
                                             more: list[int]) -> None:
    covered = covered_locations(ORACLES, LOCATIONS, FitSettings())
    rule = BootstrapRule(min_windows=n, max_seconds=1e6)
    before = np.array(counts, dtype=np.int64)
    if rule.done(before, covered, 0.0):
        assert rule.done(before + np.array(more), covered, 0.0)
    assert rule.done(np.maximum(before, rule.required(covered)), covered, 0.0)


SPHERE_END_S = 6060.0
"""docs/live.md: the default rule ends the bootstrap of SPHERE streamed as one after
101 one-minute plays (the hall camera's 120th window); the earlier rule never did
(bed1, PIR only, has 114 windows in the eight recordings)."""


def test_the_default_rule_ends_on_sphere_streamed_as_one(sphere_dir: Path,
                                                        tmp_path: Path) -> None:
    convert_sphere(sphere_dir, tmp_path / "sphere")
    dep = read_deployment(tmp_path / "sphere" / "deployment.toml")
    recs = read_recordings(dep, sorted(p for p in (tmp_path / "sphere").iterdir()
                                       if p.is_dir()), labelled=False, what="recording")
    settings = FitSettings()
    covered = covered_locations(dep.oracle_info, dep.locations, settings)
    rule, earlier = BootstrapRule(), BootstrapRule(max_seconds=90 * 86_400.0)
    evidence = BootstrapEvidence(dep.n_locations, settings)
    ended = None
    for _ in bootstrap_plays(evidence, recs, dep):
        if ended is None and rule.done(evidence.counts, covered, evidence.seconds):
            ended = evidence.seconds
    assert ended == SPHERE_END_S < rule.max_seconds
    # every covered room then had its windows; bed1 never reaches the full minimum
    bed1 = dep.locations.index("bed1")
    assert covered[bed1] == WEAK_COVERED and evidence.counts[bed1] < earlier.min_windows
