"""The top-level report of ``greenloc reproduce``: one page linking the studies."""

from __future__ import annotations

import os
from pathlib import Path

from greenloc.atomic import write_text


def write_index_report(out_dir: str | os.PathLike[str],
                       studies: list[tuple[str, Path | None, str]]) -> Path:
    """Write ``out_dir/report.md`` linking each study's report.

    Parameters
    ----------
    out_dir : path
        The folder that holds the studies.
    studies : list of (title, report path or None, note)
        A study that did not run has no report; its note says why.
    """
    root = Path(out_dir)
    lines = ["# greenloc: reproduction of Kozlowski et al. (2018)", "",
             "Each study has its own folder with its configuration (`config.toml`), "
             "per-play records (`records.parquet`), tables (CSV and Markdown), figures "
             "(PNG and PDF) and report.", ""]
    for title, report, note in studies:
        if report is None:
            lines.append(f"- **{title}**: not run. {note}")
        else:
            link = Path(os.path.relpath(report, root)).as_posix()
            lines.append(f"- **{title}**: [{link}]({link}). {note}".rstrip())
    return write_text(root / "report.md", "\n".join(lines) + "\n")
