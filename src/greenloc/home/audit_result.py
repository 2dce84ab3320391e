"""The camera audit's result: plain data, shared by the audit and the recordings.

:class:`CameraAudit` (one sequence) and :class:`CameraReport` (one camera) are
what :func:`greenloc.datasets.audit.audit_cameras` returns and what a
:class:`~greenloc.home.recording.Recording` carries in ``camera_audit``. They
live apart from the audit's rules so that the recording can hold one without
importing the audit (which itself works on recordings).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from greenloc.errors import GreenlocError

DEFAULT_MIN_WINDOWS = 30
"""Labelled detection windows a camera needs before the audit may remap it."""
DEFAULT_MIN_SHARE = 0.5
"""Share of a camera's labelled detection windows its majority room needs."""


class CameraAuditWarning(UserWarning):
    """Warning category of the camera audit.

    The loader no longer warns (each recording carries its audit in
    ``Recording.camera_audit``); the category stays so that code which filters
    it keeps working.
    """


@dataclass(frozen=True)
class CameraReport:
    """The audit of one camera in one sequence.

    Attributes
    ----------
    sensor : str
        Oracle sensor name (``"camera:kitchen"``).
    own_room : str
        The room the camera file is named for.
    n_windows : int
        Windows with at least one detection.
    n_labelled : int
        Of those, windows with a ground-truth label.
    room_windows : dict of str to int
        Labelled detection windows per labelled room, most first.
    agreement : float
        Share of the labelled detection windows labelled ``own_room`` (NaN if none).
    majority_room : str or None
        The labelled room with most detection windows (None if none).
    majority_share : float
        Its share of the labelled detection windows (NaN if none).
    implied_room : str
        The room the audit takes the camera to see.
    strong : bool
        Whether the evidence meets ``min_windows`` and ``min_share``.
    """

    sensor: str
    own_room: str
    n_windows: int
    n_labelled: int
    room_windows: dict[str, int]
    agreement: float
    majority_room: str | None
    majority_share: float
    implied_room: str
    strong: bool


@dataclass(frozen=True)
class CameraAudit:
    """The camera audit of one sequence (see the module docstring for the rules)."""

    sequence: str
    status: str
    cameras: tuple[CameraReport, ...]
    remap: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    suspects: tuple[str, ...] = ()
    n_windows: int = 0
    n_labelled: int = 0
    min_windows: int = DEFAULT_MIN_WINDOWS
    min_share: float = DEFAULT_MIN_SHARE

    def camera(self, sensor: str) -> CameraReport:
        """The report of one camera (``"camera:kitchen"`` or ``"kitchen"``)."""
        for c in self.cameras:
            if sensor in (c.sensor, c.sensor.split(":", 1)[-1]):
                return c
        raise GreenlocError(
            f"no camera {sensor!r} in the audit of {self.sequence}; cameras: "
            f"{', '.join(c.sensor for c in self.cameras)}")
