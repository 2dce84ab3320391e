"""MQTT topic filters: which topic names a filter matches, and whether two filters meet
(the switch and own-topic checks rest on them)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from greenloc.live.topics import filter_matches, filters_overlap

LEVELS = st.sampled_from(["a", "b", "", "status"])
NAMES = st.lists(LEVELS, min_size=1, max_size=4).map("/".join)
FILTERS = st.tuples(st.lists(st.one_of(LEVELS, st.just("+")), min_size=0, max_size=4),
                    st.booleans()).filter(lambda x: x[0] or x[1]).map(
    lambda x: "/".join([*x[0], "#"] if x[1] else x[0]))


def test_the_mqtt_rules() -> None:
    assert filter_matches("a/+/c", "a/b/c") and not filter_matches("a/+/c", "a/b/c/d")
    assert filter_matches("a/#", "a") and filter_matches("a/#", "a/b/c")
    assert filter_matches("#", "x/y") and not filter_matches("a/#", "b")
    assert not filter_matches("a/+", "a") and filter_matches("+/+", "/x")
    assert filters_overlap("a/+/c", "+/b/#") and not filters_overlap("a/+", "b/#")
    assert filters_overlap("a/#", "a") and not filters_overlap("a/+/c", "a/+")


@given(topic_filter=FILTERS, name=NAMES)
def test_a_name_is_a_filter_that_meets_exactly_what_matches_it(topic_filter: str,
                                                               name: str) -> None:
    assert filters_overlap(topic_filter, name) == filter_matches(topic_filter, name)
    assert filters_overlap(name, topic_filter) == filter_matches(topic_filter, name)


@given(first=FILTERS, second=FILTERS, name=NAMES)
def test_two_filters_matching_one_name_meet(first: str, second: str, name: str) -> None:
    if filter_matches(first, name) and filter_matches(second, name):
        assert filters_overlap(first, second)
    assert filters_overlap(first, second) == filters_overlap(second, first)
