"""Credentials, ACLs, TLS, and bad messages, against a real mosquitto."""

from __future__ import annotations

import json
import ssl
import threading
from pathlib import Path
from typing import Any

import paho.mqtt.client as paho
import pytest
from click.testing import CliRunner
from paho.mqtt.enums import CallbackAPIVersion, MQTTProtocolVersion

from greenloc.cli import main
from tests.live import synth
from tests.live.conftest import USERS, Broker, stop, with_live
from tests.live.test_broker import start_serve


def _serve(home: dict[str, Path], broker_url: str, state: Path, *extra: str) -> Any:
    return CliRunner().invoke(main, ["serve", "--deployment", str(home["deployment"]),
                                     "--model", str(home["model"]), "--broker", broker_url,
                                     "--state", str(state), "--device", synth.DEVICE, *extra])


def test_refuses_to_start_without_credentials(home: dict[str, Path], tmp_path: Path) -> None:
    result = _serve(home, "mqtt://127.0.0.1:1", tmp_path / "s")
    assert result.exit_code == 2
    assert "refusing to connect without credentials" in result.output
    result = _serve(home, "mqtt://greenloc:secret@127.0.0.1:1", tmp_path / "s", "--insecure")
    assert result.exit_code == 2 and "must not hold credentials" in result.output
    assert "--password" not in [o for p in main.commands["serve"].params for o in p.opts]


def test_a_wrong_password_is_refused(home: dict[str, Path], make_broker: Any,
                                     tmp_path: Path) -> None:
    broker = make_broker()
    wrong = tmp_path / "wrong.pw"
    wrong.write_text("not-the-password\n")
    result = _serve(home, broker.url, tmp_path / "s", "--username", "greenloc",
                    "--password-file", str(wrong))
    assert result.exit_code == 2
    assert "refused the connection" in result.output and "Not authorized" in result.output


def test_the_acl_refuses_a_write_outside_the_services_topics(make_broker: Any,
                                                             observe: Any) -> None:
    broker = make_broker()
    observer = observe(broker)
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id="as-greenloc",
                         protocol=MQTTProtocolVersion.MQTTv5)
    client.username_pw_set("greenloc", USERS["greenloc"])
    acks: dict[int, Any] = {}
    done = threading.Condition()

    def on_publish(_c: Any, _u: Any, mid: int, reason: Any, _p: Any) -> None:
        with done:
            acks[mid] = reason
            done.notify_all()

    client.on_publish = on_publish
    client.connect("127.0.0.1", broker.port)
    client.loop_start()
    try:
        outside = client.publish("espresense/devices/fake/kitchen-node", '{"rssi": -50}', qos=1)
        inside = client.publish("greenloc/fake/location", '{"location": "kitchen"}', qos=1)
        with done:
            done.wait_for(lambda: {outside.mid, inside.mid} <= set(acks), timeout=10)
        assert acks[outside.mid].is_failure and "authorized" in str(acks[outside.mid])
        assert not acks[inside.mid].is_failure
        observer.wait(lambda: "greenloc/fake/location" in observer.messages, 10,
                      "the allowed write")
        assert "espresense/devices/fake/kitchen-node" not in observer.messages
    finally:
        client.loop_stop()
        client.disconnect()


def test_tls_with_a_ca_made_for_the_test(home: dict[str, Path], make_broker: Any,
                                         observe: Any, tmp_path: Path) -> None:
    broker = make_broker(tls=True)
    # without the test's CA the broker's certificate is not trusted
    client = paho.Client(CallbackAPIVersion.VERSION2)
    client.tls_set()
    with pytest.raises(ssl.SSLCertVerificationError):
        client.connect("127.0.0.1", broker.port)
    observer = observe(broker)
    log = tmp_path / "serve.log"
    serve = start_serve(home, broker, tmp_path / "state", tmp_path, observer, log,
                        "--ca-file", str(broker.folder / "ca.crt"))
    assert stop(serve, log) == 0, log.read_text()
    assert f"connected to mqtts://127.0.0.1:{broker.port}" in log.read_text()


BAD: list[tuple[str, str, bytes | str]] = [
    ("malformed_json", "espresense/devices/{d}/kitchen-node", b"{not json"),
    ("unknown_node", "espresense/devices/{d}/garage-node", {"rssi": -60}),
    ("missing_rssi", "espresense/devices/{d}/kitchen-node", {"distance": 2.0}),
    ("non_numeric_rssi", "espresense/devices/{d}/kitchen-node", {"rssi": "-60"}),
    ("rss_out_of_range", "espresense/devices/{d}/kitchen-node", {"rssi": 5}),
    ("rss_out_of_range", "espresense/devices/{d}/living-node", {"rssi": -200}),
    ("too_large", "espresense/devices/{d}/kitchen-node", b"{" + b" " * 70_000 + b"}"),
    ("time_backwards", "espresense/devices/{d}/kitchen-node", {"rssi": -60, "timestamp": 999}),
    ("missing_timestamp", "espresense/devices/{d}/hall-node", b'{"rssi": -60}'),
    ("bad_payload", "home/pir/upstairs", b"MAYBE"),
    ("unknown_camera", "frigate/events",
     {"type": "new", "after": {"camera": "garage", "id": "x", "label": "person",
                               "start_time": 1000.5}}),
]


def test_bad_messages_are_counted_dropped_and_exported(home: dict[str, Path], make_broker: Any,
                                                       observe: Any, tmp_path: Path) -> None:
    home = with_live(home, tmp_path, stats_seconds=0.5, lag_windows=0)  # each window at once
    broker = make_broker()
    observer = observe(broker)
    log = tmp_path / "serve.log"
    serve = start_serve(home, broker, tmp_path / "state", tmp_path, observer, log,
                        "--clock", "payload")
    sender = _sensors(broker)
    try:
        device = synth.DEVICE
        rss = f"espresense/devices/{device}/kitchen-node"
        sender.publish(rss, json.dumps({"rssi": -55.0, "timestamp": 1000.2}), qos=1)
        sender.publish(rss.replace("kitchen", "living"),  # two nodes: the device announced
                       json.dumps({"rssi": -60.0, "timestamp": 1000.3}), qos=1)
        for _, topic, payload in BAD:
            body = payload if isinstance(payload, bytes) else json.dumps(
                payload if "timestamp" in payload else {**payload, "timestamp": 1000.4})
            sender.publish(topic.format(d=device), body, qos=1)
        for k in range(1, 4):
            sender.publish(rss, json.dumps({"rssi": -56.0, "timestamp": 1000.2 + k}), qos=1)
        expected: dict[str, int] = {}
        for reason, _, _ in BAD:
            expected[reason] = expected.get(reason, 0) + 1
        stats_topic = f"greenloc/{device}/stats"

        def counted() -> bool:
            last = observer.messages.get(stats_topic)
            return bool(last) and json.loads(last[-1])["service"]["dropped"] == expected

        observer.wait(counted, 20, f"the counters {expected}")
        assert len(observer.messages[f"greenloc/{device}/location"]) == 3  # still localising
        assert serve.poll() is None
        doc = json.loads(observer.messages[stats_topic][-1])
        assert doc["accepted"] == {"rss": 5}
        assert doc["dropped"]["rss_out_of_range"] == 2
    finally:
        sender.loop_stop()
        sender.disconnect()
    assert stop(serve, log) == 0
    text = log.read_text()
    assert "dropped a message on espresense/devices" in text
    assert (tmp_path / "state" / "stats.json").is_file()


def _sensors(broker: Broker) -> paho.Client:
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id="test-sensors")
    client.username_pw_set("sensors", USERS["sensors"])
    client.connect("127.0.0.1", broker.port)
    client.loop_start()
    return client

