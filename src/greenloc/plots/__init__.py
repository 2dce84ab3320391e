"""Tables, figures and Markdown reports from per-play records.

The end of greenloc's data flow: it reads pandas DataFrames of per-play records
(one row per play; see ``docs/reports.md`` for the columns) and writes CSV,
Markdown, PNG and PDF. It depends on numpy, pandas and matplotlib only (figures
are bare :class:`matplotlib.figure.Figure` objects drawn off-screen, never through
pyplot), and on no other greenloc package but :mod:`greenloc.errors`.

- :mod:`greenloc.plots.simulation`: the simulation study (paper section 4, Figs 2-10);
- :mod:`greenloc.plots.validation`: the SPHERE validation (Tables 1-2, Figs 14-19);
- :mod:`greenloc.plots.paper`: the paper's published numbers and claims, as data.
"""

from greenloc.plots.simulation import (
    figure_dependence_vs_play,
    figure_error_vs_coverage,
    figure_error_vs_play,
    layout_runs,
    paper_comparison_simulation,
    summarise_simulation,
    write_simulation_report,
)
from greenloc.plots.validation import (
    at_points,
    figure_validation_dependence,
    figure_validation_error,
    oracle_use,
    reinforced_vs_control_test,
    table1,
    table1_markdown,
    table2,
    table2_markdown,
    write_validation_report,
)

__all__ = [
    "at_points",
    "figure_dependence_vs_play",
    "figure_error_vs_coverage",
    "figure_error_vs_play",
    "figure_validation_dependence",
    "figure_validation_error",
    "layout_runs",
    "oracle_use",
    "paper_comparison_simulation",
    "reinforced_vs_control_test",
    "summarise_simulation",
    "table1",
    "table1_markdown",
    "table2",
    "table2_markdown",
    "write_simulation_report",
    "write_validation_report",
]
