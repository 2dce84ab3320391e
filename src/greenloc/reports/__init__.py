"""Reports from per-play records: statistics, figures and Markdown text.

The end of greenloc's data flow: it reads pandas DataFrames of per-play records
(one row per play, with the columns of :mod:`greenloc.records`; see
``docs/reports.md``) and writes CSV, Markdown, PNG and PDF. It depends on numpy,
pandas and matplotlib (figures are bare :class:`matplotlib.figure.Figure` objects
drawn off-screen, never through pyplot), and on no other greenloc package but
:mod:`greenloc.errors`, :mod:`greenloc.atomic` and :mod:`greenloc.records`.

Statistics, figures and report text are apart:

- :mod:`greenloc.reports.columns`: the record columns read, checked against the schema, and units;
- :mod:`greenloc.reports.checks`: the statistics' input checks, at their boundary (each
  public statistic that takes records checks them once);
- the numbers, as DataFrames, by study: :mod:`greenloc.reports.simulation_stats`
  (summaries, the paper's claims judged), :mod:`greenloc.reports.validation_stats`
  (Tables 1-2, headroom, the paired test, the duty cycles),
  :mod:`greenloc.reports.energy_stats` (the energy per run) and what they share,
  :mod:`greenloc.reports.stats` (bands, the policy order, judgements, trade-offs);
- :mod:`greenloc.reports.positions`: room accuracy by the recording's place in the test
  stream and by what covers the true room;
- :mod:`greenloc.reports.figures`: the figure builders;
- :mod:`greenloc.reports.text`: Markdown tables and prose;
- :mod:`greenloc.reports.files`: saving figures atomically;
- :mod:`greenloc.reports.simulation` and :mod:`greenloc.reports.validation`: the two
  studies (paper sections 4 and 5), composing the above and writing the files;
- :mod:`greenloc.reports.paper`: the paper's published numbers and claims, as data.
"""

from greenloc.reports.energy_stats import run_energy
from greenloc.reports.figures import (
    figure_dependence_vs_play,
    figure_energy_tradeoff,
    figure_error_vs_coverage,
    figure_error_vs_play,
    figure_simulation_tradeoff,
    figure_validation_dependence,
    figure_validation_error,
    figure_validation_tradeoff,
)
from greenloc.reports.positions import accuracy_by_position
from greenloc.reports.simulation import paper_comparison_simulation, write_simulation_report
from greenloc.reports.simulation_stats import (
    layout_runs,
    simulation_claims,
    simulation_tradeoff,
    summarise_simulation,
)
from greenloc.reports.text import table1_markdown, table2_markdown
from greenloc.reports.validation import write_validation_report
from greenloc.reports.validation_stats import (
    at_points,
    energy_at_points,
    headroom_share,
    oracle_use,
    reinforced_vs_control_test,
    table1,
    table2,
    validation_energy,
    validation_tradeoff,
)

__all__ = [
    "accuracy_by_position",
    "at_points",
    "energy_at_points",
    "figure_dependence_vs_play",
    "figure_energy_tradeoff",
    "figure_error_vs_coverage",
    "figure_error_vs_play",
    "figure_simulation_tradeoff",
    "figure_validation_dependence",
    "figure_validation_error",
    "figure_validation_tradeoff",
    "headroom_share",
    "layout_runs",
    "oracle_use",
    "paper_comparison_simulation",
    "reinforced_vs_control_test",
    "run_energy",
    "simulation_claims",
    "simulation_tradeoff",
    "summarise_simulation",
    "table1",
    "table1_markdown",
    "table2",
    "table2_markdown",
    "validation_energy",
    "validation_tradeoff",
    "write_simulation_report",
    "write_validation_report",
]
