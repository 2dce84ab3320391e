"""The engine without a broker, driven by the replay's own event stream: the batch run's
decisions, a crash and a resume, several devices, a door contact, the model folder's
weak sensors' table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import greenloc.live.replay as rp
from greenloc.live.adapters import Inbox
from greenloc.live.checkpoint import safe_name
from greenloc.live.engine import Engine
from greenloc.live.mqtt import parse_broker
from greenloc.live.service import read_setup
from greenloc.live.topics import DeviceFilter
from greenloc.localiser import save_state
from greenloc.observations import symmetric_weak_table
from tests.live import synth
from tests.live.logcapture import live_log
from tests.live.test_broker import assert_same_as_batch


class _Loop:
    """The replay's events into an engine, its commands and records back: a broker in a
    function call."""

    def __init__(self, home: dict[str, Path], state: Path, devices: tuple[str, ...],
                 twin: str | None = None, setup: Any = None) -> None:
        self.twin = twin
        self.setup = setup if setup is not None else read_setup(home["deployment"],
                                                                home["model"])
        self.dep, self.cfg = self.setup.deployment, self.setup.config
        self.events, self.cameras, self.play_windows, self.window_s = rp._events(
            self.dep, self.cfg, home["recording"], synth.DEVICE)
        self.shared = rp._Shared(wanted={c: True for c in self.cameras}, online=True)
        self.player = rp.SwitchPlayer(self.cfg, self.dep)
        self.echo = True
        """Answer the switches' commands on their state topics (play Frigate, the plugs)."""
        self.published: list[tuple[str, str]] = []
        self.logged = live_log()
        self.engine = self.make(state, devices)

    def make(self, state: Path, devices: tuple[str, ...]) -> Engine:
        inbox = Inbox(self.cfg, self.dep, "payload", DeviceFilter(devices))
        return self.setup.engine(state, inbox, self._publish)

    def _publish(self, topic: str, payload: str, *, retain: bool = False,
                 qos: int = 0) -> None:
        self.published.append((topic, payload))
        if topic.endswith("/play"):
            self.shared.play_ends.append(json.loads(payload)["end_s"])
        answer = self.player.command(topic, payload.encode(), self.shared.wanted)
        if answer is not None and self.echo:
            self.engine.handle(answer[0], answer[1].encode(), False, 0.0)

    def publish(self, topic: str, payload: str, qos: int = 0) -> Any:
        self.engine.handle(topic, payload.encode(), False, 0.0)
        if self.twin is not None and topic.startswith("espresense/"):
            self.engine.handle(topic.replace(synth.DEVICE, self.twin), payload.encode(),
                               False, 0.0)
        return self

    def wait_for_publish(self, timeout: float | None = None) -> None:
        return None

    def run(self, events: list[Any]) -> dict[str, Any]:
        opts = rp.ReplayOptions(recording=Path("."), deployment=Path("."), broker="mqtt://x",
                                device=synth.DEVICE, speed=1e6, sync_timeout=1e-9)
        return rp._Player(self, parse_broker("mqtt://x"), self.cfg, synth.DEVICE,
                          self.cameras, self.shared, opts).run(
            events, self.play_windows, self.window_s)


def _plays(state: Path, device: str = synth.DEVICE) -> pd.DataFrame:
    return pd.read_csv(state / "devices" / safe_name(device) / "plays.csv")


def _windows(state: Path, device: str = synth.DEVICE) -> pd.DataFrame:
    return pd.read_csv(state / "devices" / safe_name(device) / "locations.csv")


def test_engine_gives_the_batch_decisions(home: dict[str, Path], batch: list[dict[str, Any]],
                                          tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    loop.run(loop.events)
    loop.engine.close()
    plays = _plays(tmp_path / "state")
    assert_same_as_batch(plays, batch)
    s2 = plays["mode"] == "S2"
    np.testing.assert_allclose(plays.loc[s2, "energy_j"], plays.loc[s2, "energy_rss_only_j"])
    assert (plays.loc[~s2, "energy_j"] > plays.loc[~s2, "energy_rss_only_j"]).all()
    windows = _windows(tmp_path / "state")
    assert len(windows) == len(batch) * loop.play_windows
    assert set(windows["location"]) <= set(synth.LOCATIONS)
    lag = loop.cfg.presence.lag_windows  # the last play's last windows are owed at the end
    assert sum(t.endswith("/location") for t, _ in loop.published) == len(windows) - lag
    stats = loop.engine.stats.summary()
    assert set(stats["accepted"]) == {"rss", "camera", "pir", "clock"}
    assert stats["dropped"] == {}


def test_a_crash_mid_play_resumes_from_checkpoints_and_journal(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    state = tmp_path / "state"
    loop = _Loop(home, state, (synth.DEVICE,))
    cut = len(loop.events) * 9 // 20 + 37  # inside a play
    loop.run(loop.events[:cut])
    loop.engine.writer.flush()  # the process dies: no close, the journal as it is
    loop.engine.state.release()  # (its lock goes with it)
    loop.engine = loop.make(state, (synth.DEVICE,))
    assert len(loop.engine.tracks) == 1
    loop.run(loop.events[cut:])
    loop.engine.close()
    assert_same_as_batch(_plays(state), batch)


class _HeldWriter:
    """The checkpoint writer of a process about to die: it keeps its jobs, and runs the
    first ``k`` of them when the test says the process died."""

    def __init__(self) -> None:
        self.jobs: list[Any] = []

    def save(self, path: Path, state: Any) -> None:
        self.jobs.append(lambda: save_state(path, state))

    def call(self, job: Any) -> None:
        self.jobs.append(job)

    def check(self) -> None:
        return None

    def flush(self) -> None:
        return None


def test_a_crash_at_any_point_of_the_writers_queue_at_a_play_end_resumes(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    """The process dies after its writer ran only the first k jobs queued around a play's
    end (checkpoint, journal pruning), for every k: a journal segment goes only once
    its play is checkpointed, so the resume gives the batch plays."""
    k, n_jobs = 0, None
    while n_jobs is None or k <= n_jobs:
        state = tmp_path / f"state{k}"
        loop = _Loop(home, state, (synth.DEVICE,))
        start = len(loop.events) * 9 // 20 + 37  # inside a play
        per_play = len(loop.events) // len(batch)
        loop.run(loop.events[:start])
        loop.engine.writer.flush()
        real, held = loop.engine.writer, _HeldWriter()
        loop.engine.outputs.writer = held  # type: ignore[assignment]
        ended = len(loop.shared.play_ends)
        loop.run(loop.events[start:start + per_play])
        assert len(loop.shared.play_ends) > ended, "no play ended while the writer was held"
        n_jobs = len(held.jobs)
        for job in held.jobs[:k]:
            job()
        loop.engine.state.release()  # the process dies: its lock goes with it
        real.close()
        loop.engine = loop.make(state, (synth.DEVICE,))
        loop.run(loop.events[start + per_play:])
        loop.engine.close()
        assert_same_as_batch(_plays(state), batch)
        k += 1
    assert n_jobs >= 2  # the checkpoint and the pruning at least


def test_a_checkpoint_older_than_the_journal_loses_the_plays_between_and_goes_on(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    """A state folder whose journal starts a play after the device's checkpoint (as the
    version before this one could leave it): the device goes on from the journal's
    play, the lost play is logged, nothing is raised."""
    state = tmp_path / "state"
    loop = _Loop(home, state, (synth.DEVICE,))
    start = len(loop.events) * 9 // 20 + 37
    per_play = len(loop.events) // len(batch)
    loop.run(loop.events[:start])
    loop.engine.writer.flush()
    real, held = loop.engine.writer, _HeldWriter()
    loop.engine.outputs.writer = held  # type: ignore[assignment]
    loop.run(loop.events[start:start + per_play])
    saves = [j for j in held.jobs if "save_state" in j.__code__.co_names]
    assert saves
    for job in held.jobs:
        if job not in saves:
            job()  # the journal pruned, the checkpoint never written
    loop.engine.state.release()
    real.close()
    loop.engine = loop.make(state, (synth.DEVICE,))
    assert any("(lost); it goes on from play" in line for line in loop.logged), loop.logged
    loop.run(loop.events[start + per_play:])
    loop.engine.close()
    assert len(_plays(state)) == len(batch) - 1


def test_one_engine_serves_several_devices(home: dict[str, Path], batch: list[dict[str, Any]],
                                           tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", ("*",), twin="apple:1005:9-26")
    loop.run(loop.events)
    loop.engine.close()
    assert sorted(loop.engine.tracks) == ["apple:1005:9-26", synth.DEVICE]
    for device in loop.engine.tracks:  # the same readings, the same seed: the same plays
        assert_same_as_batch(_plays(tmp_path / "state", device), batch)


def test_a_door_contact_goes_through_the_engine(door_home: dict[str, Path],
                                                door_batch: list[dict[str, Any]],
                                                tmp_path: Path) -> None:
    batch = door_batch
    loop = _Loop(door_home, tmp_path / "state", (synth.DEVICE,))
    sent = loop.run(loop.events)
    loop.engine.close()
    assert sent["door"] > 2 and loop.engine.stats.summary()["accepted"]["door"] == sent["door"]
    assert_same_as_batch(_plays(tmp_path / "state"), batch)
    # the door's messages were weak evidence for the updates: without them the model,
    # and so the later plays' posteriors, differ
    quiet = _Loop(door_home, tmp_path / "quiet", (synth.DEVICE,))
    quiet.run([e for e in quiet.events if e.kind != "door"])
    quiet.engine.close()
    with_door = _windows(tmp_path / "state")["probability"].to_numpy()
    without = _windows(tmp_path / "quiet")["probability"].to_numpy()
    assert with_door.shape == without.shape and not np.array_equal(with_door, without)


def test_serve_uses_the_model_folders_weak_table(tmp_path: Path) -> None:
    table = symmetric_weak_table(len(synth.LOCATIONS), 0.6)
    live = {k: v for k, v in synth.deployment().live.items() if k != "pir_hit_prob"}
    home = synth.write_home(tmp_path / "home", plays=8, live=live, weak_table=table)
    batch = synth.batch_run(home, weak_table=table)
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    assert loop.setup.weak_table is not None
    np.testing.assert_array_equal(loop.setup.weak_table, table)
    loop.run(loop.events)
    loop.engine.close()
    assert_same_as_batch(_plays(tmp_path / "state"), batch)
    # [live] pir_hit_prob is an explicit override of the folder's table
    override = synth.write_home(tmp_path / "override", plays=8, weak_table=table)
    np.testing.assert_array_equal(read_setup(override["deployment"],
                                             override["model"]).weak_table,
                                  symmetric_weak_table(len(synth.LOCATIONS), synth.PIR_HIT))


def test_a_silent_wearable_goes_away_and_comes_back(home: dict[str, Path],
                                                    batch: list[dict[str, Any]],
                                                    tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    t0 = loop.events[0].t
    gap = (t0 + 100.0, t0 + 200.0)  # the wearable silent for 100 s (away after 30 s)
    events = [e for e in loop.events if not (e.kind == "rss" and gap[0] <= e.t < gap[1])]
    loop.run(events)
    loop.engine.close()
    presence = [p for t, p in loop.published if t.endswith("/presence")]
    assert presence == ["home", "not_home", "home"]
    shown = [json.loads(p) for t, p in loop.published if t.endswith("/location")]
    last_heard = max(e.t for e in events if e.kind == "rss" and e.t < gap[0])
    silent = [m for m in shown if last_heard + 30.0 <= m["time"] + 1.0 < gap[0] + 1.0]
    assert not silent  # no estimate published while away
    assert len(shown) < len(_windows(tmp_path / "state"))
    assert set(shown[0]["probabilities"]) == set(synth.LOCATIONS)
    assert abs(sum(shown[0]["probabilities"].values()) - 1.0) < 1e-5
    assert max(shown[0]["probabilities"].values()) == shown[0]["probability"]


def test_frigate_zones_and_zigbee2mqtt_occupancy_give_the_batch_decisions(
        tmp_path: Path) -> None:
    """The living room seen as a zone of the kitchen's camera, the PIR as a Zigbee2MQTT
    occupancy sensor: other conventions, the same plays."""
    live = {**synth.deployment().live, "camera_sensor": {"kitchen_cam": "camera:kitchen"},
            "camera_zones": {"kitchen_cam": {"living_area": "camera:living"}},
            "occupancy_sensor": {"hall_motion": "pir:upstairs"}}
    home = synth.write_home(tmp_path / "home", plays=8, live=live)
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    sent = loop.run(loop.events)
    loop.engine.close()
    assert_same_as_batch(_plays(tmp_path / "state"), synth.batch_run(home))
    topics = {t for t, _ in loop.published}
    assert "frigate/kitchen_cam/detect/set" in topics
    assert not any(t.startswith("frigate/living") for t in topics)
    stats = loop.engine.stats.summary()
    assert stats["accepted"]["pir"] == sent["pir"] > 0 and stats["dropped"] == {}


def test_ignored_events_are_counted_by_reason(home: dict[str, Path], tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    for label, fp in (("car", False), ("dog", False), ("person", True)):
        after = {"camera": "kitchen_cam", "id": label, "label": label, "start_time": 1000.0,
                 "false_positive": fp}
        loop.engine.handle("frigate/events", json.dumps(
            {"type": "new", "after": after, "timestamp": 1000.0}).encode(), False, 0.0)
    loop.engine.close()
    summary = loop.engine.stats.summary()
    assert summary["ignored"] == {"other_label": 2, "false_positive": 1}
    assert summary["dropped"] == {} and summary["accepted"] == {}


def test_an_excluded_camera_stays_on_and_is_booked_always_on(home: dict[str, Path],
                                                           batch: list[dict[str, Any]],
                                                           tmp_path: Path) -> None:
    live = {**synth.deployment().live, "exclude": ["camera:living"]}
    home = synth.write_home(tmp_path / "home", live=live)
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    loop.run(loop.events)
    loop.engine.close()
    plays = _plays(tmp_path / "state")
    assert_same_as_batch(plays, batch)  # its labels count in S1 only, as before
    assert not any(t.startswith("frigate/living_cam") for t, _ in loop.published)
    assert any(t.startswith("frigate/kitchen_cam") for t, _ in loop.published)
    usual = _Loop(synth.write_home(tmp_path / "usual"), tmp_path / "usual-state",
                  (synth.DEVICE,))
    usual.run(usual.events)
    usual.engine.close()
    before = _plays(tmp_path / "usual-state")
    s2 = (plays["mode"] == "S2").to_numpy()
    # the living room's camera is never switched off: in S2 its 4 W instead of its 0.5 W
    # standby, and the RSS-only baseline holds it too (switching cannot cut it)
    np.testing.assert_allclose(plays["energy_j"][s2] - before["energy_j"][s2],
                               (4.0 - 0.5) * synth.PLAY_S)
    np.testing.assert_allclose(plays["energy_rss_only_j"] - before["energy_rss_only_j"],
                               (4.0 - 0.5) * synth.PLAY_S)


class _Lossy(_Loop):
    """A broker that loses some of the replay's RSS messages."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.dropped: dict[str, list[int]] = {}
        self.delivered: dict[str, int] = {}

    def publish(self, topic: str, payload: str, qos: int = 0) -> Any:
        seq = json.loads(payload)["seq"]
        if topic.startswith("espresense/") and seq % 40 == 7:
            self.dropped.setdefault(topic, []).append(seq)
            return self
        self.delivered[topic] = seq
        return super().publish(topic, payload, qos)


def test_messages_lost_on_the_way_are_counted_and_counters_survive_a_restart(
        home: dict[str, Path], tmp_path: Path) -> None:
    loop = _Lossy(home, tmp_path / "state", (synth.DEVICE,))
    loop.run(loop.events)
    loop.engine.publish_stats()
    loop.engine.close()
    expected = sum(sum(1 for s in seqs if s < loop.delivered[t])
                   for t, seqs in loop.dropped.items())
    assert expected > 10
    summary = loop.engine.stats.summary()
    assert summary["lost"] == expected
    assert json.loads((tmp_path / "state" / "stats.json").read_text())["lost"] == expected
    assert any("numbered message(s) never arrived" in line for line in loop.logged)
    again = loop.make(tmp_path / "state", (synth.DEVICE,))
    restored = again.stats.summary(synth.DEVICE)
    assert restored["service"] == summary
    assert restored["accepted"] == loop.engine.stats.summary(synth.DEVICE)["accepted"]
    again.close()


def test_a_complete_replay_loses_nothing(home: dict[str, Path], tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    loop.run(loop.events)
    loop.engine.close()
    assert loop.engine.stats.lost == 0
    # a redelivery, and a sender that starts numbering again, are no gap
    engine = loop.make(tmp_path / "other", (synth.DEVICE,))
    for seq in (1, 2, 2, 3, 1, 2):
        engine.intake.gaps.count("greenloc/clock", json.dumps({"seq": seq}).encode())
    assert engine.stats.lost == 0
    engine.intake.gaps.count("greenloc/clock", b'{"seq": 6}')
    assert engine.stats.lost == 3
    engine.close()


def test_two_devices_wanting_opposite_states_keep_the_cameras_on(home: dict[str, Path],
                                                               tmp_path: Path) -> None:
    from greenloc.controller import S1, S2

    loop = _Loop(home, tmp_path / "state", ("*",), twin="apple:1005:9-26")
    loop.run(loop.events[:200])
    first, second = loop.engine.tracks.values()
    commands = []
    for a, b in ((S1, S2), (S2, S1), (S2, S2), (S1, S1)):
        first.mode, second.mode = a, b
        before = len(loop.published)
        loop.engine.switch_cameras(force=True)
        sent = {p for t, p in loop.published[before:] if t.endswith("/detect/set")}
        commands.append(sent)
    loop.engine.close()
    assert commands == [{"ON"}, {"ON"}, {"OFF"}, {"ON"}]  # on if any device asks for S1


def test_a_device_first_seen_later_pays_no_switch_on_of_the_always_on_baseline(
        home: dict[str, Path], batch: list[dict[str, Any]], tmp_path: Path) -> None:
    """The always-on baseline pays the cameras' switch-on once for the home, at its first
    booked play, not again at the first play of a device that joins later."""
    loop = _Loop(home, tmp_path / "state", ("*",))
    cut = len(loop.events) // 4
    loop.run(loop.events[:cut])
    loop.twin = "apple:1005:9-26"
    loop.run(loop.events[cut:])
    loop.engine.close()
    first, second = _plays(tmp_path / "state"), _plays(tmp_path / "state", loop.twin)
    joined = int(first["play"].iloc[-1]) - int(second["play"].iloc[-1])
    assert joined > 0 and len(second) > 0
    shared = first["play"] >= joined
    home_always_on = (first["energy_always_on_j"].to_numpy()[shared.to_numpy()]
                      + second["energy_always_on_j"].to_numpy())
    alone = first["energy_always_on_j"].to_numpy()
    np.testing.assert_allclose(home_always_on, alone[1])  # no switch-on after play 0
    assert alone[0] > alone[1]  # the home's first play pays it


def test_a_numbered_payload_nested_too_deep_is_dropped_not_raised(
        home: dict[str, Path], tmp_path: Path) -> None:
    loop = _Loop(home, tmp_path / "state", (synth.DEVICE,))
    nested = b'{"seq": 1, "a": ' + b"[" * 30_000 + b"]" * 30_000 + b"}"
    loop.engine.handle(f"espresense/devices/{synth.DEVICE}/kitchen-node", nested, False, 0.0)
    loop.engine.handle(f"espresense/devices/{synth.DEVICE}/kitchen-node",
                       b'{"seq": 2' + b" " * 70_000 + b"}", False, 0.0)
    loop.engine.close()
    assert sum(loop.engine.stats.summary()["dropped"].values()) == 2


def test_the_sequence_numbers_followed_are_bounded(home: dict[str, Path], tmp_path: Path,
                                                   monkeypatch: Any) -> None:
    monkeypatch.setattr("greenloc.live.intake.MAX_NUMBERED_TOPICS", 3)
    loop = _Loop(home, tmp_path / "state", ("*",))
    gaps = loop.engine.intake.gaps
    for k in range(10):
        gaps.count(f"espresense/devices/x{k}/kitchen-node", b'{"seq": 1}')
    assert len(gaps.last) == 3
    assert set(gaps.last) == {f"espresense/devices/x{k}/kitchen-node" for k in (7, 8, 9)}
    loop.engine.close()
