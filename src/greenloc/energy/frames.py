"""Energy of per-play records (pandas DataFrames), and the share saved against a baseline.

The records hold one row per play with the columns ``oracles_on`` (bool),
``oracle_seconds`` (s) and a play-duration column (``play_seconds`` unless
told otherwise), plus whatever keys name the run a play belongs to.
:func:`saved_pct` is greenloc's one rule for the energy saved against a
baseline. See ``docs/energy.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from greenloc.energy.model import EnergyModel, _check_durations, _parts
from greenloc.errors import GreenlocError

if TYPE_CHECKING:  # loaded by the frame functions: a deployment's energy needs no pandas
    import pandas as pd


@overload
def saved_pct(energy_j: float, baseline_j: float) -> float: ...


@overload
def saved_pct(energy_j: ArrayLike, baseline_j: ArrayLike) -> NDArray[np.float64]: ...


def saved_pct(energy_j: ArrayLike, baseline_j: ArrayLike) -> float | NDArray[np.float64]:
    """Share of a baseline's energy saved, in %: ``100 * (1 - energy_j / baseline_j)``.

    Parameters
    ----------
    energy_j : float or array_like
        Energy spent, J.
    baseline_j : float or array_like
        Energy of the baseline over the same time (the oracles always on, say), J;
        broadcast against ``energy_j``.

    Returns
    -------
    float or ndarray
        A float for two scalars, else an array: negative when more was spent
        than the baseline; NaN where the baseline is not > 0 J.
    """
    energy = np.asarray(energy_j, dtype=np.float64)
    baseline = np.asarray(baseline_j, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(baseline > 0, 100.0 * (1.0 - energy / baseline), np.nan)
    if out.ndim == 0:
        return float(out)
    return out


def _keys(name: str, keys: Sequence[str]) -> list[str]:
    if isinstance(keys, str) or not all(isinstance(k, str) for k in keys):
        raise GreenlocError(f"{name} must be a sequence of column names, got {keys!r}")
    return list(keys)


def _float_column(records: pd.DataFrame, column: str) -> np.ndarray:
    import pandas as pd

    values = records[column]
    if not pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(values):
        raise GreenlocError(f"records column {column!r} must hold numbers of seconds, "
                            f"got dtype {values.dtype}")
    return values.to_numpy(dtype=np.float64, na_value=np.nan)


def play_energy_frame(records: pd.DataFrame, model: EnergyModel, *,
                      run_keys: Sequence[str] = (), play_seconds_column: str = "play_seconds",
                      order_by: str | None = None) -> pd.DataFrame:
    """Per-play records with their energy: adds ``energy_j`` and ``oracle_energy_j``.

    Parameters
    ----------
    records : pandas.DataFrame
        One row per play, with the columns ``oracles_on`` (bool: the oracle
        sensors were on in that play), ``oracle_seconds`` (seconds they were
        on, > 0 exactly when ``oracles_on``) and ``play_seconds_column``
        (duration of the play in seconds, > 0).
    model : EnergyModel
    run_keys : sequence of str, default ()
        Columns naming the run of each play (e.g. ``["policy", "layout"]``);
        switch-ons are counted within each run. Empty: all rows are one run.
    play_seconds_column : str, default "play_seconds"
        Column with each play's duration in seconds.
    order_by : str, optional
        Column giving the play order within a run (e.g. ``"play"``); its values
        must be distinct within a run. Without it, the row order is the play
        order.

    Returns
    -------
    pandas.DataFrame
        A copy of ``records`` (same index and row order) with ``energy_j``
        (whole deployment, J) and ``oracle_energy_j`` (the oracle sensors'
        part: active, standby and switch-on, J). A play switches the oracles
        on when it has them on and the previous play of its run does not; the
        first play of a run with them on counts as a switch-on.
    """
    import pandas as pd

    if not isinstance(records, pd.DataFrame):
        raise GreenlocError(f"records must be a pandas DataFrame, got {type(records).__name__}")
    if not isinstance(model, EnergyModel):
        raise GreenlocError(f"model must be an EnergyModel, got {model!r}")
    keys = _keys("run_keys", run_keys)
    order = [] if order_by is None else [order_by]
    needed = ["oracles_on", "oracle_seconds", play_seconds_column, *keys, *order]
    missing = [c for c in dict.fromkeys(needed) if c not in records.columns]
    if missing:
        raise GreenlocError(
            f"records lack the column(s) {missing}; per-play records need oracles_on (bool), "
            f"oracle_seconds (s), {play_seconds_column!r} (s) and the run keys {keys}")
    if not pd.api.types.is_bool_dtype(records["oracles_on"]) or records["oracles_on"].hasnans:
        raise GreenlocError("records column 'oracles_on' must be bool (True in S1, False in "
                            f"S2) with no missing value, got dtype {records['oracles_on'].dtype}")
    on = records["oracles_on"].to_numpy(dtype=bool)
    play_s = _float_column(records, play_seconds_column)
    oracle_s = _float_column(records, "oracle_seconds")
    _check_durations(play_s, oracle_s, records.index, "rows")
    mismatch = on != (oracle_s > 0)
    if mismatch.any():
        where = [str(records.index[i]) for i in np.flatnonzero(mismatch)[:5]]
        raise GreenlocError("oracles_on must be True exactly when oracle_seconds > 0; it is "
                            f"not in rows {', '.join(where)}")

    positions = records[keys + order].reset_index(drop=True)
    if order_by is not None:
        if positions.duplicated(keys + order).any():
            raise GreenlocError(f"order_by column {order_by!r} repeats a value within a run: "
                                "each play of a run needs its own position")
        positions = positions.sort_values(order_by, kind="stable")
    on_sorted = pd.Series(on[positions.index], index=positions.index)
    if keys:
        groups = [positions[k] for k in keys]
        previous = on_sorted.groupby(groups, sort=False, dropna=False).shift(1, fill_value=False)
    else:
        previous = on_sorted.shift(1, fill_value=False)
    previous_on = previous.sort_index().to_numpy(dtype=bool)

    parts = _parts(model, play_s, oracle_s, on & ~previous_on)
    out = records.copy()
    out["energy_j"] = parts.total_j
    out["oracle_energy_j"] = parts.oracle_j
    return out
