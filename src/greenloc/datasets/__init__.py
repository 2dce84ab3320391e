"""The SPHERE study's recorded data: the SPHERE Challenge loader and its converter
into the home's folder format, the camera audit, and the houses shipped with
greenloc.

The SPHERE Challenge layout is converted into the tables of a home's recording folder
(:func:`convert_sphere`; the format is :mod:`greenloc.home`) and windowed by the same
code. This package knows no controller: it turns files into plain arrays
(:class:`~greenloc.home.recording.Recording`). See ``docs/sphere.md``; a home's own
``deployment.toml`` and recordings are read by :mod:`greenloc.home`, which never
imports this package.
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
from greenloc.datasets.house import available_houses, house_from_dict, load_house
from greenloc.datasets.sphere import (
    ENV_VAR,
    SPHERE_N_APS,
    ConvertedSequence,
    SphereMetadata,
    convert_sphere,
    find_metadata_dir,
    list_sequences,
    load_sphere,
    load_sphere_sequence,
    read_metadata,
    sphere_deployment,
    sphere_oracles,
    sphere_root,
    sphere_tables,
)

__all__ = [
    "DEFAULT_MIN_SHARE",
    "DEFAULT_MIN_WINDOWS",
    "ENV_VAR",
    "SPHERE_N_APS",
    "CameraAudit",
    "CameraAuditWarning",
    "CameraReport",
    "ConvertedSequence",
    "SphereMetadata",
    "apply_camera_remap",
    "audit_cameras",
    "audit_detections",
    "available_houses",
    "camera_detections",
    "convert_sphere",
    "describe_remap",
    "find_metadata_dir",
    "format_audit",
    "house_from_dict",
    "list_sequences",
    "load_house",
    "load_sphere",
    "load_sphere_sequence",
    "read_metadata",
    "sphere_deployment",
    "sphere_oracles",
    "sphere_root",
    "sphere_tables",
]
