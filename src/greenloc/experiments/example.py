"""A small example deployment in the recording format, drawn by greenloc's simulator.

:func:`write_example` writes, deterministically from a seed::

    deployment.toml    6 locations (1 m cells of a simulated layout), 4 APs,
                       1 camera (hard oracle) covering one location, 2 PIRs (weak)
    train-1/, train-2/ two 5-minute recordings with labels (for fitting)
    stream/            one 5-minute recording to localise (labels for scoring)

The files generated with ``seed=0`` ship with the package;
:func:`greenloc.home.example.example_path` says where. The generator lives with the
experiments because it composes a data source (the simulator) with the format's
writer; reading the example needs neither. ``docs/format.md`` describes the format and this example.

How the recordings are drawn (one generator per recording, from the seed):

* the person's path is the simulated deployment's true movement chain, one
  step per second (:meth:`~greenloc.sim.SimulatedDeployment.sample_states`);
* one packet per second at a random time in the second (millisecond
  resolution); each AP's RSS is the path-loss mean at the person's cell plus
  shadowing, rounded to whole dBm, and is lost (empty cell) with probability
  :data:`LOSS_PROB`;
* the camera detects the person during every stay in its cell (one interval
  per stay);
* each PIR is active, each second the person spends in its cell, with
  probability :data:`PIR_HIT_PROB`, and falsely in any other second with
  probability :data:`PIR_FALSE_PROB`; consecutive active seconds form one
  interval, trimmed by up to half a second at each end;
* labels are the person's stays (one interval per stay).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from greenloc.home.deployment import DEPLOYMENT_FILE, Deployment, Oracle, write_deployment
from greenloc.home.folder import (
    Intervals,
    RecordingTables,
    RssTable,
    write_recording,
)
from greenloc.seeding import DEPLOYMENT_STREAM, PLAYS_STREAM, child_rng, child_seed
from greenloc.sim import SimulatedDeployment

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

N_LOCATIONS = 6
N_APS = 4
WEARABLE_HEIGHT_M = 1.0
"""Height of the wearable and of the APs: the simulator's radio model is planar."""
RECORDINGS: tuple[tuple[str, int], ...] = (("train-1", 300), ("train-2", 300), ("stream", 300))
"""Recording folder names and lengths in seconds."""
LOSS_PROB = 0.1
"""Probability that an AP does not hear a packet."""
PIR_HIT_PROB = 0.8
"""Probability that a PIR is active in a second the person spends in its cell."""
PIR_FALSE_PROB = 0.02
"""Probability that a PIR is active in any other second."""


class PowerFigures(TypedDict, total=False):
    """Power figures of an oracle of the example (the ``[[oracles]]`` power keys)."""

    active_w: float
    standby_w: float
    switch_on_j: float


CAMERA_POWER: PowerFigures = {"active_w": 3.5, "standby_w": 0.3, "switch_on_j": 5.0}
"""Illustrative power figures of the example camera."""
PIR_POWER: PowerFigures = {"active_w": 0.05, "standby_w": 0.05}
"""Illustrative power figures of the example PIRs."""


def _runs(states: IntArray) -> tuple[IntArray, IntArray]:
    """Start and stop (exclusive) step of each run of equal states."""
    change = np.flatnonzero(np.diff(states) != 0) + 1
    starts = np.concatenate(([0], change)).astype(np.int64)
    stops = np.concatenate((change, [states.size])).astype(np.int64)
    return starts, stops


def _example_deployment(sim: SimulatedDeployment) -> Deployment:
    names = tuple(f"cell{k}" for k in range(sim.n_cells))
    coords = np.column_stack([sim.state_coords_m, np.full(sim.n_cells, WEARABLE_HEIGHT_M)])
    aps = tuple(f"ap{k + 1}" for k in range(sim.n_aps))
    ap_pos = tuple((round(x, 3), round(y, 3), WEARABLE_HEIGHT_M)
                   for x, y in sim.ap_xy_m.tolist())
    cam, pir_a, pir_b = (names[int(c)] for c in sim.oracle_order[:3])
    oracles = (Oracle(f"camera:{cam}", "hard", (cam,), **CAMERA_POWER),
               Oracle(f"pir:{pir_a}", "weak", (pir_a,), **PIR_POWER),
               Oracle(f"pir:{pir_b}", "weak", (pir_b,), **PIR_POWER))
    live = {"rss_topic": "espresense/devices/{device}/{node}",
            "node_ap": {f"espresense-{a}": a for a in aps},
            "camera_sensor": {f"cam_{cam}": f"camera:{cam}"}}
    return Deployment(name="example", locations=names, coords_m=np.round(coords, 3),
                      ap_names=aps, ap_positions_m=ap_pos, oracles=oracles, live=live)


def _pir_intervals(active: NDArray[np.bool_], rng: np.random.Generator
                   ) -> tuple[FloatArray, FloatArray]:
    starts, stops = _runs(active.astype(np.int64))
    on = active[starts]
    starts, stops = starts[on], stops[on]
    trim = rng.uniform(0.0, 0.5, size=(starts.size, 2))
    return (np.round(starts + trim[:, 0], 3), np.round(stops - trim[:, 1], 3))


def _recording(name: str, n_steps: int, sim: SimulatedDeployment, deployment: Deployment,
               rng: np.random.Generator) -> RecordingTables:
    states = sim.sample_states(n_steps, rng)
    t = np.round(np.arange(n_steps) + rng.uniform(0.0, 1.0, n_steps), 3)
    z = rng.standard_normal((n_steps, sim.n_aps))
    rss = np.rint(sim.true_means_dbm[states] + sim.true_std_db * z)
    rss[rng.random(rss.shape) < LOSS_PROB] = np.nan

    starts, stops = _runs(states)
    loc = np.asarray(deployment.locations)
    starts_f, stops_f = starts.astype(np.float64), stops.astype(np.float64)
    cam = deployment.hard_oracles[0]
    cam_idx = deployment.locations.index(cam.covers[0])
    seen = states[starts] == cam_idx
    parts_start, parts_end, parts_sensor = [starts_f[seen]], [stops_f[seen]], \
        [np.full(int(seen.sum()), cam.name)]
    u = rng.random((len(deployment.weak_oracles), n_steps))
    for pir, draw in zip(deployment.weak_oracles, u, strict=True):
        here = states == deployment.locations.index(pir.covers[0])
        active = np.where(here, draw < PIR_HIT_PROB, draw < PIR_FALSE_PROB)
        s, e = _pir_intervals(active, rng)
        parts_start.append(s)
        parts_end.append(e)
        parts_sensor.append(np.full(s.size, pir.name))
    oracles = Intervals(start_s=np.concatenate(parts_start), end_s=np.concatenate(parts_end),
                        location=np.full(sum(p.size for p in parts_start), ""),
                        sensor=np.concatenate(parts_sensor))
    labels = Intervals(start_s=starts_f, end_s=stops_f, location=loc[states[starts]])
    return RecordingTables(name=name, rss=RssTable(t_s=t, rss_dbm=rss,
                                                   ap_names=deployment.ap_names),
                           oracles=oracles, labels=labels)


def write_example(dst: str | os.PathLike[str], seed: int = 0) -> Path:
    """Write the example deployment into the folder ``dst`` (created if missing).

    The same seed writes the same bytes. Returns ``dst``.
    """
    where = Path(dst)
    sim = SimulatedDeployment.generate(N_LOCATIONS, N_APS, child_rng(seed, DEPLOYMENT_STREAM))
    deployment = _example_deployment(sim)
    write_deployment(deployment, where / DEPLOYMENT_FILE)
    recordings_seed = child_seed(seed, PLAYS_STREAM)
    for k, (name, n_steps) in enumerate(RECORDINGS):
        tables = _recording(name, n_steps, sim, deployment, child_rng(recordings_seed, k))
        write_recording(tables, where / name)
    return where
