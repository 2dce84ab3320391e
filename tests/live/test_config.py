"""LiveConfig by concern: its parts' keys make one flat [live] table, in the order the
docs and the refusals list them, each read as an attribute of the config."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from greenloc.errors import GreenlocError
from greenloc.live.config import LiveConfig, LivePresence, LiveTopics, live_config
from greenloc.settings import flat_keys, flat_values
from tests.live import synth


def test_the_table_is_the_parts_keys_in_order_each_in_one_part() -> None:
    parts = [flat_keys(info.annotation)  # type: ignore[arg-type]
             for info in LiveConfig.__pydantic_fields__.values()]  # type: ignore[attr-defined]
    keys = [k for part in parts for k in part]
    assert keys == list(flat_keys(LiveConfig)) and len(set(keys)) == len(keys) == 39
    assert keys[:2] == ["rss_topic", "camera_topic"]
    assert keys[-2:] == ["confirm_seconds", "confirm_tries"]
    assert not set(keys) & {f.name for f in dataclasses.fields(LiveConfig)}


def test_each_key_reads_flat_as_its_parts_value() -> None:
    config = LiveConfig(lag_windows=0, rss_topic="a/{device}/{node}", confirm_tries=7)
    assert config.presence == dataclasses.replace(LivePresence(), lag_windows=0)
    assert config.topics == LiveTopics(rss_topic="a/{device}/{node}")
    assert (config.presence.lag_windows, config.topics.rss_topic,
            config.commands.confirm_tries) == (0, "a/{device}/{node}", 7)
    assert flat_values(config)["confirm_tries"] == 7
    assert config.topic("x", "y") == "greenloc/x/y"
    assert pickle.loads(pickle.dumps(config)) == config
    with pytest.raises(AttributeError, match="no attribute 'rss_topc'"):
        _ = config.rss_topc


def test_a_flat_key_given_in_python_is_checked_by_its_part() -> None:
    with pytest.raises(GreenlocError, match=r"^lag_windows must be a number in \[0, 600\], "
                                            r"got 601$"):
        LiveConfig(lag_windows=601)
    assert dataclasses.replace(LiveConfig(), devices=("a",)).names.devices == ("a",)


def test_the_deployments_table_is_read_into_the_parts() -> None:
    dep = synth.deployment()
    live = {**dep.live, "devices": ["+"], "away_seconds": 5.0, "confirm_seconds": 2.0}
    config = live_config(dataclasses.replace(dep, live=live), "deployment.toml")
    assert config.names.devices == ("*",)  # a lone '+' is any device
    assert (config.presence.away_seconds, config.commands.confirm_seconds) == (5.0, 2.0)
    with pytest.raises(GreenlocError, match=r"^deployment.toml: \[live\]: unknown key\(s\) zz; "
                                            r"valid keys: rss_topic, camera_topic, "):
        live_config(dataclasses.replace(dep, live={**dep.live, "zz": 1}), "deployment.toml")
