"""Audit of the hard oracles (cameras) of a recording against its location labels.

Some public SPHERE sequences carry swapped camera files (the "kitchen" file holds
the living-room camera's detections and vice versa). Wrong oracle labels corrupt
the re-estimated model, so before trusting a camera the audit counts, for each
camera, the windows with a detection per labelled room, and infers which camera
room each camera file actually sees. Nothing is hard-coded per sequence.

Rules (parameters ``min_windows`` and ``min_share``):

* A camera's *majority room* is the labelled room holding most of its detection
  windows (windows with a detection and a ground-truth label); its *agreement* is
  the share of those windows labelled with the camera's own room.
* The evidence is *strong* when the camera has at least ``min_windows`` labelled
  detection windows and the majority room holds at least ``min_share`` of them.
* A camera with strong evidence for a majority room other than its own is taken
  to see that room when it is another camera's room (a *move*); when it is a room
  without a camera, the camera is a *suspect* (there is nothing it could be
  remapped to: its labels are kept).
* Status ``"ok"``: no move. ``"remap"``: the moves, with the other cameras kept
  in place, form a permutation of the camera rooms; :attr:`CameraAudit.remap`
  holds it. ``"inconsistent"``: moves that are no permutation (two cameras
  claiming one room, or a camera moving to a room whose own camera stays): the
  recording is left unchanged. ``"unlabelled"``: no labels,
  nothing can be audited. Suspects do not change the status (they are listed in
  :attr:`CameraAudit.suspects`).

The SPHERE loader runs the audit once per sequence and keeps the result on the
recording (``Recording.camera_audit``), whatever its status; callers read it
there instead of re-running the audit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from greenloc.errors import GreenlocError
from greenloc.home.audit_result import (
    DEFAULT_MIN_SHARE,
    DEFAULT_MIN_WINDOWS,
    CameraAudit,
    CameraReport,
)
from greenloc.home.audit_result import CameraAuditWarning as CameraAuditWarning
from greenloc.home.recording import House, Recording
from greenloc.observations import NO_LABEL


def describe_remap(remap: Mapping[str, str]) -> str:
    """``"video_kitchen -> living, video_living_room -> kitchen"``-style text."""
    if not remap:
        return "(none)"
    return ", ".join(f"{s} -> {room}" for s, room in sorted(remap.items()))


def audit_detections(
    sequence: str,
    detections: Mapping[str, NDArray[np.bool_]],
    labels: NDArray[np.int64],
    house: House,
    *,
    min_windows: int = DEFAULT_MIN_WINDOWS,
    min_share: float = DEFAULT_MIN_SHARE,
) -> CameraAudit:
    """Audit raw camera detections against window labels.

    ``detections`` maps each oracle sensor of ``house.oracle_locations`` to a
    boolean (W,) array (window has a detection); ``labels`` is (W,) of location
    indices, -1 where unlabelled.
    """
    if min_windows < 1 or not 0.0 < min_share <= 1.0:
        raise GreenlocError(
            f"camera audit needs min_windows >= 1 and 0 < min_share <= 1, got "
            f"{min_windows} and {min_share}")
    labels = np.asarray(labels, dtype=np.int64)
    n_win = labels.shape[0]
    labelled = labels != NO_LABEL
    rooms = {s: house.oracle_locations[s] for s in detections if s in house.oracle_locations}
    unknown = [s for s in detections if s not in house.oracle_locations]
    if unknown:
        raise GreenlocError(
            f"camera audit of {sequence}: unknown oracle sensor(s) {', '.join(unknown)}; "
            f"house {house.name!r} knows {', '.join(house.oracle_locations)}")
    camera_rooms = set(rooms.values())
    reports: list[CameraReport] = []
    notes: list[str] = []
    moves: dict[str, str] = {}
    suspects: list[str] = []
    for sensor in sorted(detections):
        det = np.asarray(detections[sensor], dtype=bool)
        if det.shape != (n_win,):
            raise GreenlocError(
                f"camera audit of {sequence}: detections of {sensor} have shape {det.shape}, "
                f"expected ({n_win},)")
        own = rooms[sensor]
        lab = labels[det & labelled]
        counts = np.bincount(lab, minlength=house.n_locations)
        n_lab = int(lab.size)
        order = np.argsort(-counts, kind="stable")
        room_windows = {house.locations[i]: int(counts[i]) for i in order if counts[i] > 0}
        if n_lab:
            maj = house.locations[int(order[0])]
            share = float(counts[order[0]] / n_lab)
            agreement = float(counts[house.index(own)] / n_lab)
        else:
            maj, share, agreement = None, float("nan"), float("nan")
        strong = n_lab >= min_windows and share >= min_share
        implied = own
        if strong and maj is not None and maj != own:
            if maj in camera_rooms:
                implied = maj
                moves[sensor] = maj
                notes.append(f"{sensor} sees {maj} ({share:.0%} of {n_lab} windows), "
                             f"not {own}")
            else:
                suspects.append(sensor)
                notes.append(f"{sensor} sees mostly {maj} ({share:.0%} of {n_lab} windows), "
                             f"a room without a camera: labels kept")
        elif n_lab < min_windows and n_lab and maj != own:
            notes.append(f"{sensor}: too little evidence ({n_lab} labelled windows) to act on")
        reports.append(CameraReport(
            sensor=sensor, own_room=own, n_windows=int(det.sum()), n_labelled=n_lab,
            room_windows=room_windows, agreement=agreement, majority_room=maj,
            majority_share=share, implied_room=implied, strong=strong))

    def result(status: str, remap: dict[str, str] | None = None) -> CameraAudit:
        return CameraAudit(sequence=sequence, status=status, cameras=tuple(reports),
                           remap=remap or {}, notes=tuple(notes), suspects=tuple(suspects),
                           n_windows=n_win,
                           n_labelled=int(labelled.sum()), min_windows=min_windows,
                           min_share=min_share)

    if not labelled.any():
        notes = ["no location labels: the cameras cannot be audited"]
        return result("unlabelled")
    if not moves:
        return result("ok")
    implied_rooms = [r.implied_room for r in reports]
    if len(set(implied_rooms)) == len(implied_rooms):
        return result("remap", dict(moves))
    notes.append("the implied remap " + describe_remap(moves)
                 + " is not a permutation of the camera rooms: not applied")
    return result("inconsistent")


def camera_detections(recording: Recording) -> dict[str, NDArray[np.bool_]]:
    """Per oracle sensor of a recording, whether the camera file has a detection in
    each window (independent of any remap applied to its labels)."""
    out: dict[str, NDArray[np.bool_]] = {}
    for sensor, lab in recording.oracle_labels.items():
        frames = recording.oracle_frames.get(sensor)
        out[sensor] = frames > 0 if frames is not None else lab != NO_LABEL
    return out


def audit_cameras(
    recording: Recording,
    *,
    min_windows: int = DEFAULT_MIN_WINDOWS,
    min_share: float = DEFAULT_MIN_SHARE,
) -> CameraAudit:
    """Audit the cameras of a recording against its location labels.

    The audit reads the raw detections of each camera file (so the result is the
    same whether or not a remap has already been applied). See the module
    docstring for the rules.
    """
    return audit_detections(recording.name, camera_detections(recording), recording.labels,
                            recording.house, min_windows=min_windows, min_share=min_share)


def apply_camera_remap(recording: Recording, remap: Mapping[str, str]) -> Recording:
    """A copy of ``recording`` whose camera ``sensor`` reports location ``remap[sensor]``.

    The remap is relative to the camera files' own rooms (applying it twice is the
    same as once); the result's ``camera_remap`` records it.
    """
    house = recording.house
    det = camera_detections(recording)
    new_labels = dict(recording.oracle_labels)
    applied = dict(recording.camera_remap)
    for sensor, room in remap.items():
        if sensor not in det:
            raise GreenlocError(
                f"camera remap of {recording.name}: no oracle sensor {sensor!r}; "
                f"sensors: {', '.join(sorted(det)) or '(none)'}")
        idx = house.index(room)
        new_labels[sensor] = np.where(det[sensor], idx, NO_LABEL).astype(np.int64)
        if house.oracle_locations.get(sensor) == room:
            applied.pop(sensor, None)
        else:
            applied[sensor] = room
    return replace(recording, oracle_labels=new_labels, camera_remap=applied)


def _pct(x: float) -> str:
    return "-" if np.isnan(x) else f"{100 * x:.0f} %"


def format_audit(audits: Sequence[CameraAudit]) -> str:
    """A readable Markdown table of camera audits (``greenloc sphere-audit``)."""
    head = ("| sequence | camera | own room | windows | labelled | agreement | "
            "labelled rooms (windows) | sees | status |")
    lines = [head, "|" + "---|" * 9]
    for a in audits:
        for c in a.cameras:
            rooms = ", ".join(f"{r} {n}" for r, n in list(c.room_windows.items())[:4]) or "-"
            lines.append(
                f"| {a.sequence} | {c.sensor.split(':', 1)[-1]} | {c.own_room} | {c.n_windows} "
                f"| {c.n_labelled} | {_pct(c.agreement)} | {rooms} | {c.implied_room} "
                f"| {a.status} |")
    lines.append("")
    for a in audits:
        if a.status == "remap":
            lines.append(f"{a.sequence}: remap {describe_remap(a.remap)}")
        elif a.status in ("inconsistent", "unlabelled"):
            lines.append(f"{a.sequence}: {a.status}: {'; '.join(a.notes)}")
    if audits:
        lines.append(f"(evidence needed to remap a camera: >= {audits[0].min_windows} labelled "
                     f"windows, majority share >= {_pct(audits[0].min_share)})")
    return "\n".join(lines).rstrip() + "\n"
