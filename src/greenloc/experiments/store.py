"""A results folder that survives interruption: one atomic file per finished task."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from greenloc.atomic import TEMP_SUFFIX, write_text, write_with
from greenloc.errors import GreenlocError
from greenloc.experiments.config import read_toml, to_toml

CONFIG_NAME = "config.toml"
PARTS_DIR = "parts"


class ResultStore:
    """A folder holding a study's resolved config, its finished tasks and records.

    Parameters
    ----------
    root : path
        The output folder (created if missing).
    config : dict
        The resolved configuration. A folder that already holds a different one is
        refused, so that results of two configurations are never mixed.
    """

    def __init__(self, root: str | Path, config: dict[str, Any]) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise GreenlocError(f"{self.root}: exists and is not a folder")
        self.root.mkdir(parents=True, exist_ok=True)
        self.config = config
        self._claim(config)
        parts = self.root / PARTS_DIR
        parts.mkdir(exist_ok=True)
        # a process killed while writing leaves its temporary file behind: drop it (the
        # task it belonged to is not done and runs again)
        for folder in (self.root, parts):
            for stale in folder.glob(f".*{TEMP_SUFFIX}"):
                stale.unlink(missing_ok=True)

    def _claim(self, config: dict[str, Any]) -> None:
        path = self.root / CONFIG_NAME
        if path.exists():
            saved = read_toml(path)
            if _canonical(saved) != _canonical(config):
                diff = sorted(k for k in set(saved) | set(config) if saved.get(k) != config.get(k))
                raise GreenlocError(
                    f"{self.root} holds results of another configuration (differs in: "
                    f"{', '.join(diff)}); use another --out folder or delete that one")
        else:
            write_text(path, to_toml(config))

    def part_path(self, key: str) -> Path:
        """Where the records of task ``key`` live."""
        return self.root / PARTS_DIR / f"{key}.parquet"

    def is_done(self, key: str) -> bool:
        """Whether task ``key`` has finished (its file is complete by construction)."""
        return self.part_path(key).exists()

    def save_part(self, key: str, frame: pd.DataFrame) -> None:
        """Store the records of a finished task atomically."""
        write_with(self.part_path(key), lambda fh: frame.to_parquet(fh, index=False),
                   binary=True)

    def gather(self, keys: Iterable[str], sort_by: list[str]) -> pd.DataFrame:
        """All tasks' records in one frame, in a canonical order."""
        frames = [pd.read_parquet(self.part_path(k)) for k in keys]
        if not frames:
            raise GreenlocError(f"{self.root}: no finished task to gather")
        records = pd.concat(frames, ignore_index=True)
        return records.sort_values(sort_by, kind="stable").reset_index(drop=True)

    def write_records(self, records: pd.DataFrame, name: str = "records.parquet") -> Path:
        """Write the gathered records atomically."""
        return write_with(self.root / name, lambda fh: records.to_parquet(fh, index=False),
                          binary=True)


def _canonical(config: dict[str, Any]) -> str:
    return json.dumps(config, sort_keys=True, default=str)
