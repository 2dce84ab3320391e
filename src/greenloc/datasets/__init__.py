"""Recorded data sources: house geometry, windowed recordings, the SPHERE loader
and the camera audit.

This package knows no controller: it turns files into plain arrays
(:class:`Recording`) and :class:`~greenloc.observations.Play` objects.
"""

from greenloc.datasets.audit import (
    DEFAULT_MIN_SHARE,
    DEFAULT_MIN_WINDOWS,
    CameraAudit,
    CameraAuditWarning,
    CameraReport,
    apply_camera_remap,
    audit_cameras,
    audit_detections,
    camera_detections,
    describe_remap,
    format_audit,
)
from greenloc.datasets.recording import (
    House,
    Recording,
    available_houses,
    house_from_dict,
    load_house,
)
from greenloc.datasets.sphere import (
    ENV_VAR,
    SphereMetadata,
    find_metadata_dir,
    list_sequences,
    load_sphere,
    load_sphere_sequence,
    read_metadata,
    sphere_root,
)

__all__ = [
    "DEFAULT_MIN_SHARE",
    "DEFAULT_MIN_WINDOWS",
    "ENV_VAR",
    "CameraAudit",
    "CameraAuditWarning",
    "CameraReport",
    "House",
    "Recording",
    "SphereMetadata",
    "apply_camera_remap",
    "audit_cameras",
    "audit_detections",
    "available_houses",
    "camera_detections",
    "describe_remap",
    "find_metadata_dir",
    "format_audit",
    "house_from_dict",
    "list_sequences",
    "load_house",
    "load_sphere",
    "load_sphere_sequence",
    "read_metadata",
    "sphere_root",
]
