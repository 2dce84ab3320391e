"""A small synthetic home for the live tests: a deployment, recordings, a fitted model,
and the batch run the live service must reproduce."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from greenloc.agents import make_agent, make_policy
from greenloc.controller import Controller
from greenloc.envs import SensingEnv
from greenloc.experiments.adaptive import run_episode
from greenloc.hmm import GaussianHMM
from greenloc.home.deployment import Deployment, Oracle, Timing, write_deployment
from greenloc.home.folder import (
    Intervals,
    RecordingTables,
    RssTable,
    read_recording,
    write_recording,
)
from greenloc.home.stream import SequenceStream, StreamSequence
from greenloc.live.switches import Actuator, switched_by
from greenloc.localiser import AdaptiveLocaliser, ModelFolder, load_state, save_model_folder
from greenloc.observations import symmetric_weak_table
from greenloc.reestimate import PaperUpdate
from greenloc.seeding import AGENT_STREAM, child_rng

LOCATIONS = ("kitchen", "living", "hall", "bedroom")
COORDS = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 4.0, 0.0], [0.0, 4.0, 0.0]])
APS = ("ap1", "ap2", "ap3", "ap4")
AP_XYZ = np.array([[0.0, 0.0, 2.0], [5.0, 0.0, 2.0], [5.0, 4.0, 2.0], [0.0, 4.0, 2.0]])
NODES = {"kitchen-node": "ap1", "living-node": "ap2", "hall-node": "ap3", "bedroom-node": "ap4"}
CAMERAS = {"kitchen_cam": "camera:kitchen", "living_cam": "camera:living"}
PIRS = {"upstairs": "pir:upstairs"}
DOORS = {"front_door": "door:front"}
DOOR_HOLD_S = 10.0
WINDOW_S = 1.0
PLAY_S = 30.0
SEED = 7
EPSILON = 0.3
PIR_HIT = 0.8
DEVICE = "irk:0a1b2c3d"


def deployment(play_s: float = PLAY_S, door: bool = False,
               actuators: dict[str, Actuator] | None = None) -> Deployment:
    """The synthetic home; its [controller] and [live] tables set for the tests. With
    ``door``, a door contact in the hall too; ``actuators``: oracle -> its actuator (the
    others the defaults: Frigate detection for the cameras)."""
    doors = (Oracle("door:front", "weak", ("hall",), sensor="door"),) if door else ()
    live: dict[str, Any] = {"node_ap": NODES, "camera_sensor": CAMERAS, "pir_sensor": PIRS,
                            "pir_hit_prob": PIR_HIT}
    if door:
        live |= {"door_sensor": DOORS, "door_hold_seconds": DOOR_HOLD_S}
    oracles = (Oracle("camera:kitchen", "hard", ("kitchen",)),
               Oracle("camera:living", "hard", ("living",), active_w=4.0, standby_w=0.5,
                      switch_on_j=10.0),
               Oracle("pir:upstairs", "weak", ("hall", "bedroom")), *doors)
    oracles = tuple(switched_by(o, actuators[o.name]) if o.name in (actuators or {}) else o
                    for o in oracles)
    return Deployment(
        name="testhome", locations=LOCATIONS, coords_m=COORDS, ap_names=APS,
        oracles=oracles,
        timing=Timing(window_seconds=WINDOW_S, play_seconds=play_s),
        controller={"policy": "epsilon-greedy", "epsilon": EPSILON, "seed": SEED},
        live=live)


def _means(shift_db: float) -> np.ndarray:
    d = np.linalg.norm(COORDS[:, None, :] - AP_XYZ[None, :, :], axis=2)
    means = -45.0 - 22.0 * np.log10(d + 1.0)
    means[:, 2] += shift_db
    return means


def _path(rng: np.random.Generator, t0: float, seconds: float) -> list[tuple[float, float, int]]:
    """Stays (start, end, location) covering [t0, t0 + seconds)."""
    stays, t, loc = [], t0, int(rng.integers(len(LOCATIONS)))
    while t < t0 + seconds:
        d = float(rng.uniform(15.0, 70.0))
        stays.append((t, min(t + d, t0 + seconds), loc))
        t += d
        loc = int((loc + rng.choice([1, 3, 2], p=[0.45, 0.45, 0.1])) % len(LOCATIONS))
    return stays


def _detections(rng: np.random.Generator, start: float, end: float
                ) -> list[tuple[float, float]]:
    out, t = [], start + float(rng.uniform(0.0, 3.0))
    while t < end:
        e = min(t + float(rng.uniform(2.0, 12.0)), end)
        out.append((round(t, 3), round(e, 3)))
        t = e + float(rng.uniform(1.0, 6.0))
    return out


def _door_openings(seed: int, stays: list[tuple[float, float, int]]) -> list[float]:
    """When the hall's door opens or closes: once or twice in each stay in the hall, at
    least the hold time apart (so that the door's intervals never overlap)."""
    rng = np.random.default_rng([seed, 1])
    times: list[float] = []
    for s, e, loc in stays:
        if LOCATIONS[loc] != "hall":
            continue
        t = s + float(rng.uniform(0.0, 4.0))
        while t < e and (not times or t >= times[-1] + DOOR_HOLD_S):
            times.append(round(t, 3))
            t += DOOR_HOLD_S + float(rng.uniform(5.0, 30.0))
    return times


def recording_tables(name: str, seed: int, t0: float, seconds: float, shift_db: float,
                     labels: bool, door: bool = False) -> RecordingTables:
    """A recording: a walk through the home, RSS from the four APs, camera detections in
    the kitchen and the living room, a PIR upstairs (and with ``door`` the hall's door
    opening or closing, each an interval of the door's hold time)."""
    rng = np.random.default_rng(seed)
    stays = _path(rng, t0, seconds)
    means = _means(shift_db)
    t_rows, rss_rows = [], []
    sensors, starts, ends, where = [], [], [], []
    for s, e, loc in stays:
        second = np.floor(s)
        while second < e:
            for j in range(len(APS)):
                if rng.random() < 0.75:
                    t = round(second + float(rng.uniform(0.0, 1.0)), 3)
                    if s <= t < e:
                        row = [np.nan] * len(APS)
                        row[j] = round(float(means[loc, j] + rng.normal(0.0, 4.0)), 1)
                        t_rows.append(t)
                        rss_rows.append(row)
            second += 1.0
        if LOCATIONS[loc] in ("kitchen", "living"):
            for a, b in _detections(rng, s, e):
                sensors.append(f"camera:{LOCATIONS[loc]}")
                starts.append(a)
                ends.append(b)
                where.append("")
        else:
            for a, b in _detections(rng, s, e):
                sensors.append("pir:upstairs")
                starts.append(a)
                ends.append(b)
                where.append(LOCATIONS[loc])
    if door:
        for t in _door_openings(seed, stays):
            sensors.append("door:front")
            starts.append(t)
            ends.append(t + DOOR_HOLD_S)
            where.append("")
    order = np.argsort(t_rows, kind="stable")
    rss = RssTable(t_s=np.array(t_rows)[order], rss_dbm=np.array(rss_rows)[order],
                   ap_names=APS)
    oracles = Intervals(start_s=np.array(starts), end_s=np.array(ends),
                        location=np.array(where, dtype=str), sensor=np.array(sensors, dtype=str))
    lab = None
    if labels:
        lab = Intervals(start_s=np.array([s for s, _, _ in stays]),
                        end_s=np.array([e for _, e, _ in stays]),
                        location=np.array([LOCATIONS[loc] for _, _, loc in stays], dtype=str))
    return RecordingTables(name=name, rss=rss, oracles=oracles, labels=lab, start_s=t0,
                           end_s=t0 + seconds)


def write_home(root: Path, plays: int = 20, play_s: float = PLAY_S, door: bool = False,
               live: dict[str, Any] | None = None,
               weak_table: np.ndarray | None = None,
               actuators: dict[str, Actuator] | None = None) -> dict[str, Path]:
    """Deployment, training and test recordings, and the fitted model folder under
    ``root``; ``live`` replaces the deployment's [live] table, ``weak_table`` goes into
    the model folder, ``actuators`` names how oracles are switched. With ``door`` the
    model learns from the weak sensors too (the paper's update with soft labels), so that
    the door's evidence counts."""
    dep = deployment(play_s, door, actuators)
    if live is not None:
        dep = replace(dep, live=live)
    paths = {"deployment": root / "deployment.toml", "train": root / "train",
             "recording": root / "test", "model": root / "model"}
    write_deployment(dep, paths["deployment"])
    write_recording(recording_tables("train", 1, 0.0, 1800.0, 0.0, labels=True, door=door),
                    paths["train"])
    write_recording(recording_tables("test", 2, 1000.0, plays * play_s, 7.0, labels=True,
                                     door=door), paths["recording"])
    train = read_recording(paths["train"], dep, require_labels=True)
    model = GaussianHMM().fit(train.rss_dbm, train.labels, dep.n_locations)
    info = {"model": {"locations": list(LOCATIONS), "access_points": list(APS)}}
    method = PaperUpdate(label_mode="soft") if door else None
    save_model_folder(paths["model"], ModelFolder(
        AdaptiveLocaliser(model, dep.coords_m, method=method), weak_table, info))
    return paths


def batch_run(paths: dict[str, Path], dep: Deployment | None = None,
              weak_table: np.ndarray | None = None) -> list[dict[str, Any]]:
    """The same components in batch: SensingEnv over a SequenceStream of the recording,
    driven by run_episode with the agent of the deployment's [controller] table; the
    weak sensors' model ``weak_table`` (default: the symmetric one of ``PIR_HIT``)."""
    dep = dep or deployment()
    rec = read_recording(paths["recording"], dep)
    table = symmetric_weak_table(len(LOCATIONS), PIR_HIT) if weak_table is None else weak_table
    stream = SequenceStream([StreamSequence.from_recording(rec)], dep.timing.play_windows,
                            dep.coords_m, weak_table=table)
    localiser = load_state(paths["model"] / "localiser.npz").localiser
    env = SensingEnv(stream, localiser=localiser)
    agent = make_agent("sarsa", env.observation_space, env.action_space,
                       policy=make_policy("epsilon-greedy", epsilon=EPSILON),
                       seed=child_rng(SEED, AGENT_STREAM))
    return run_episode(env, Controller(agent))
