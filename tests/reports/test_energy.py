"""Energy per run, its tables, the error-against-energy figures, and skipping old records.

Simulation records: 5 APs, 10 cells, full coverage; policies greedy, always-on and
always-off; layouts 0 and 1; four plays of 10 s. Every play costs 50 J with the
oracles on (5 W) and 10 J with them off (1 W); greedy layout 0 is in S1 for plays
0-1 (120 J in all: 3 W, 40 % saved against 200 J always on), layout 1 for play 0
(80 J: 2 W, 60 % saved). Control = 4; the system output is 1.5 + 0.5 layout for
greedy, 0.5 always on, 4 always off.

Validation records: scenario A; policies greedy and always-on; runs 0 and 1;
eight plays of 60 s (fraction (k + 1) / 8); 120 J a play with the oracles on
(2 W), 30 J off (0.5 W). Greedy run 0 is in S1 for plays 0-1 (420 J: 0.875 W,
56.25 % saved against 960 J), run 1 for plays 0-3 (600 J: 1.25 W, 37.5 %).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from greenloc.errors import GreenlocError
from greenloc.reports import (
    energy_at_points,
    figure_simulation_tradeoff,
    figure_validation_tradeoff,
    layout_runs,
    run_energy,
    simulation_tradeoff,
    summarise_simulation,
    validation_energy,
    validation_tradeoff,
    write_simulation_report,
    write_validation_report,
)
from greenloc.reports.columns import ENERGY
from tests.reports.synthetic import sim_frame, sim_play, val_frame, val_play

SQRT2 = math.sqrt(2.0)


def make_sim() -> pd.DataFrame:
    rows = []
    for policy in ("greedy", "always-on", "always-off"):
        for layout in (0, 1):
            for play in range(4):
                if policy == "greedy":
                    s1 = play < 2 - layout
                    system = 1.5 + 0.5 * layout
                else:
                    s1 = policy == "always-on"
                    system = 0.5 if s1 else 4.0
                rows.append(sim_play(
                    "S1" if s1 else "S2", policy=policy, layout=layout, play=play,
                    err_underlying_m=1.0, err_control_m=4.0, err_reinforced_m=system,
                    err_reinforced_rss_m=2.0 + 0.5 * layout, play_seconds=10.0,
                    energy_j=50.0 if s1 else 10.0, energy_always_on_j=50.0,
                    energy_rss_only_j=10.0))
    return sim_frame(rows)


def make_val() -> pd.DataFrame:
    rows = []
    for policy in ("greedy", "always-on"):
        for run in (0, 1):
            for play in range(8):
                s1 = policy == "always-on" or play < 2 * (run + 1)
                rows.append(val_play(
                    "S1" if s1 else "S2", policy=policy, run=run, play=play,
                    fraction=(play + 1) / 8, err_control_m=5.0, err_reinforced_rss_m=4.0,
                    err_reinforced_m=0.5 if policy == "always-on" else 4.0 - s1,
                    play_seconds=60.0, energy_j=120.0 if s1 else 30.0,
                    energy_always_on_j=120.0, energy_rss_only_j=30.0))
    return val_frame(rows)


@pytest.fixture(scope="module")
def sim() -> pd.DataFrame:
    return make_sim()


@pytest.fixture(scope="module")
def val() -> pd.DataFrame:
    return make_val()


def _policy(frame: pd.DataFrame, policy: str) -> pd.Series:
    rows = frame[frame["policy"] == policy]
    assert len(rows) == 1
    return rows.iloc[0]


def test_run_energy_by_hand(sim: pd.DataFrame) -> None:
    runs = run_energy(sim[sim["policy"] == "greedy"], ["policy", "layout"])
    np.testing.assert_allclose(runs["energy_j"], [120.0, 80.0])
    np.testing.assert_allclose(runs["power_w"], [3.0, 2.0])
    np.testing.assert_allclose(runs["saved_pct"], [40.0, 60.0])
    np.testing.assert_allclose(runs["always_on_power_w"], 5.0)
    np.testing.assert_allclose(runs["rss_only_power_w"], 1.0)
    np.testing.assert_allclose(runs["rss_only_saved_pct"], 80.0)
    units = layout_runs(sim)
    assert set(units["power_w"][units["policy"] == "always-off"]) == {1.0}


def test_simulation_summary_has_energy(sim: pd.DataFrame) -> None:
    by_policy = summarise_simulation(sim, by=("policy",))
    g = _policy(by_policy, "greedy")
    assert g["energy_j_mean"] == pytest.approx(100.0)
    assert g["energy_j_std"] == pytest.approx(40.0 / SQRT2)
    assert g["power_w_mean"] == pytest.approx(2.5)
    assert g["power_w_std"] == pytest.approx(1.0 / SQRT2)
    assert g["saved_pct_mean"] == pytest.approx(50.0)
    assert g["saved_pct_std"] == pytest.approx(20.0 / SQRT2)
    on = _policy(by_policy, "always-on")
    assert (on["power_w_mean"], on["saved_pct_mean"], on["saved_pct_std"]) == (5.0, 0.0, 0.0)
    assert _policy(by_policy, "always-off")["saved_pct_mean"] == pytest.approx(80.0)
    # the energy of a run is over all its plays, not the last ones
    last = summarise_simulation(sim, last_plays=1, by=("policy",))
    assert _policy(last, "greedy")["energy_j_mean"] == pytest.approx(100.0)


def test_simulation_tradeoff_and_figure(sim: pd.DataFrame) -> None:
    table = simulation_tradeoff(sim, last_plays=2)
    assert list(table["policy"]) == ["greedy", "always-off", "always-on"]
    assert list(table["reference"]) == [False, True, True]
    g = _policy(table, "greedy")
    assert g["error_m_mean"] == pytest.approx(1.75)
    assert g["error_m_std"] == pytest.approx(0.5 / SQRT2)
    assert g["control_m_mean"] == pytest.approx(4.0)
    assert g["power_w_mean"] == pytest.approx(2.5)
    fig = figure_simulation_tradeoff(sim, last_plays=2)
    ax = fig.axes[0]
    markers = {c.get_label(): c.lines[0].get_xydata()[0] for c in ax.containers}
    np.testing.assert_allclose(markers["Greedy"], [2.5, 1.75])
    np.testing.assert_allclose(markers["Oracles always on"], [5.0, 0.5])
    np.testing.assert_allclose(markers["Oracles always off"], [1.0, 4.0])
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert lines["Control (static model)"].get_ydata()[0] == pytest.approx(4.0)
    assert lines["Energy, oracles always on"].get_xdata()[0] == pytest.approx(5.0)
    assert lines["Energy, oracles never on"].get_xdata()[0] == pytest.approx(1.0)
    saved = figure_simulation_tradeoff(sim, {"policy": "greedy"}, x="saved_pct")
    markers = {c.get_label(): c.lines[0].get_xydata()[0] for c in saved.axes[0].containers}
    assert list(markers) == ["Greedy"]
    assert markers["Greedy"][0] == pytest.approx(50.0)
    lines = {line.get_label(): line for line in saved.axes[0].get_lines()}
    assert lines["Energy, oracles never on"].get_xdata()[0] == pytest.approx(80.0)
    with pytest.raises(GreenlocError, match="x must be"):
        figure_simulation_tradeoff(sim, x="joules")  # type: ignore[arg-type]


def test_validation_energy_at_points(val: pd.DataFrame) -> None:
    table = energy_at_points(val).set_index(["policy", "quantity"])
    saved = table.loc[("greedy", "saved_pct")]
    # up to play 1 both runs had the oracles on; up to play 3 run 0 saved 37.5 %
    assert saved["p25_mean"] == pytest.approx(0.0)
    assert saved["p50_mean"] == pytest.approx(37.5 / 2)
    assert saved["p100_mean"] == pytest.approx((56.25 + 37.5) / 2)
    assert saved["p100_std"] == pytest.approx(18.75 / SQRT2)
    assert saved["p100_n"] == 2
    energy = table.loc[("greedy", "energy_j")]
    assert energy["p50_mean"] == pytest.approx((300.0 + 480.0) / 2)
    assert energy["p100_mean"] == pytest.approx(510.0)
    power = table.loc[("greedy", "power_w")]
    assert power["p100_mean"] == pytest.approx((0.875 + 1.25) / 2)
    assert table.loc[("always-on", "power_w")]["p25_mean"] == pytest.approx(2.0)
    whole = validation_energy(val)
    g = _policy(whole, "greedy")
    assert g["energy_j_mean"] == pytest.approx(510.0)
    assert g["saved_pct_mean"] == pytest.approx(46.875)
    assert g["rss_only_power_w_mean"] == pytest.approx(0.5)


def test_validation_tradeoff_and_figure(val: pd.DataFrame) -> None:
    table = validation_tradeoff(val, "A")
    g = _policy(table, "greedy")
    assert (g["n_runs"], g["error_m_mean"], g["error_m_std"]) == (2, 4.0, 0.0)
    assert g["power_w_mean"] == pytest.approx(1.0625)
    assert _policy(table, "always-on")["error_m_mean"] == pytest.approx(0.5)
    fig = figure_validation_tradeoff(val, "A", band="ci95")
    markers = {c.get_label(): c for c in fig.axes[0].containers}
    np.testing.assert_allclose(markers["Greedy"].lines[0].get_xydata()[0], [1.0625, 4.0])
    assert "Oracles always off" not in markers
    # ci95 x error bar: 1.96 std / sqrt(2) either side of the mean
    segment = markers["Greedy"].lines[2][0].get_segments()[0]
    half = 1.96 * (0.375 / SQRT2) / SQRT2
    np.testing.assert_allclose(segment[:, 0], [1.0625 - half, 1.0625 + half])
    with pytest.raises(GreenlocError, match="scenario 'B'"):
        validation_tradeoff(val, "B")


def test_simulation_report_with_energy(sim: pd.DataFrame, tmp_path: Path) -> None:
    report = write_simulation_report(sim, tmp_path, last_plays=2)
    text = report.read_text(encoding="utf-8")
    assert "## Energy" in text and "Energy is not reported" not in text
    assert "| Energy per run (J) | Average power (W) | Saved vs always-on (%) |" in text
    assert "| Greedy | 2 | 100.0 (28.3) | 2.50 (0.71) | 50.0 (14.1) | 5.00 (0.00) | " \
           "1.00 (0.00) |" in text
    assert "| Greedy | 100 % | 2 | 100.0 (28.3) |" in text  # by policy and coverage
    for ext in ("png", "pdf"):
        assert (tmp_path / "figures" / f"energy_tradeoff.{ext}").stat().st_size > 1000
    assert "](figures/energy_tradeoff.png)" in text
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert summary.loc[summary["policy"] == "greedy", "saved_pct_mean"].item() == 50.0
    assert "power_w_std" in pd.read_csv(tmp_path / "summary_by_coverage.csv").columns
    tradeoff = pd.read_csv(tmp_path / "energy_tradeoff.csv")
    assert list(tradeoff["policy"]) == ["greedy", "always-off", "always-on"]


def test_validation_report_with_energy(val: pd.DataFrame, tmp_path: Path) -> None:
    report = write_validation_report(val, tmp_path, formats=("png", "pdf"))
    text = report.read_text(encoding="utf-8")
    assert "| A | Greedy | 2 | 510.0 (127.3) | 1.06 (0.27) | 46.9 (13.3) | 2.00 (0.00) | " \
           "0.50 (0.00) |" in text
    assert "| Greedy | 0.0 (0.0) | 18.8 (26.5) | 46.9 (13.3) | 2 |" in text  # saved at points
    for ext in ("png", "pdf"):
        assert (tmp_path / "figures" / f"energy_tradeoff_A.{ext}").stat().st_size > 1000
    energy = pd.read_csv(tmp_path / "energy.csv")
    assert set(energy["quantity"]) >= {"energy_j", "power_w", "saved_pct"}
    assert set(pd.read_csv(tmp_path / "energy_tradeoff.csv")["scenario"]) == {"A"}


@pytest.mark.parametrize("how", ["absent", "nan", "partial"])
def test_reports_skip_missing_energy(sim: pd.DataFrame, val: pd.DataFrame, tmp_path: Path,
                                     how: str) -> None:
    def spoil(frame: pd.DataFrame) -> pd.DataFrame:
        if how == "absent":
            return frame.drop(columns=list(ENERGY))
        out = frame.copy()
        out.loc[out.index if how == "nan" else out.index[:1], "energy_j"] = math.nan
        return out

    why = {"absent": "the records have no column(s) play_seconds", "nan":
           "column(s) energy_j hold no values", "partial": "1 of "}[how]
    for write, records, folder in ((write_simulation_report, spoil(sim), "sim"),
                                   (write_validation_report, spoil(val), "val")):
        out = tmp_path / folder
        text = write(records, out, formats=()).read_text(encoding="utf-8")
        assert f"Energy is not reported: {why}" in text
        assert not list(out.rglob("energy*"))
    assert "saved_pct_mean" not in pd.read_csv(tmp_path / "sim" / "summary.csv").columns
    with pytest.raises(GreenlocError, match="energy cannot be summarised"):
        simulation_tradeoff(spoil(sim))
    with pytest.raises(GreenlocError, match="energy cannot be summarised"):
        energy_at_points(spoil(val))


def test_bad_energy_values(sim: pd.DataFrame, val: pd.DataFrame, tmp_path: Path) -> None:
    with pytest.raises(GreenlocError, match=r"energy_rss_only_j.*negative"):
        summarise_simulation(sim.assign(energy_rss_only_j=-1.0))
    with pytest.raises(GreenlocError, match=r"play_seconds.*positive"):
        write_validation_report(val.assign(play_seconds=0.0), tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_the_share_saved_follows_the_energy_layers_rule() -> None:
    """plots computes the shares saved with greenloc.energy.saved_pct, the one rule."""
    from greenloc.energy import saved_pct
    from greenloc.reports.energy_stats import energy_quantities

    rng = np.random.default_rng(3)
    always_on = rng.uniform(10.0, 1e6, 200)
    sums = pd.DataFrame({"play_seconds": rng.uniform(1.0, 1e4, 200),
                         "energy_j": always_on * rng.uniform(0.0, 1.3, 200),
                         "energy_always_on_j": always_on,
                         "energy_rss_only_j": always_on * rng.uniform(0.0, 1.0, 200)})
    out = energy_quantities(sums)
    np.testing.assert_array_equal(out["saved_pct"],
                                  saved_pct(sums["energy_j"], sums["energy_always_on_j"]))
    np.testing.assert_array_equal(out["rss_only_saved_pct"],
                                  saved_pct(sums["energy_rss_only_j"], always_on))
    np.testing.assert_array_equal(out["saved_pct"],
                                  100.0 * (1.0 - sums["energy_j"] / always_on))  # as before
