"""Bad parameters, observations and evidence raise GreenlocError saying what is wrong."""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenloc import GaussianHMM, GreenlocError

START = np.array([0.5, 0.3, 0.2])
TRANS = np.array([[0.8, 0.1, 0.1], [0.1, 0.8, 0.1], [0.2, 0.2, 0.6]])
MEANS = np.array([[-50.0, -70.0], [-60.0, -60.0], [-70.0, -50.0]])
STDS = np.full((3, 2), 4.0)


def _good() -> GaussianHMM:
    return GaussianHMM.from_params(START, TRANS, MEANS, STDS)


def _with(**changes: np.ndarray) -> Callable[[], GaussianHMM]:
    params = {"startprob": START, "transmat": TRANS, "means": MEANS, "stds": STDS} | changes
    return lambda: GaussianHMM.from_params(**params)


def _bad_means_partial_nan() -> np.ndarray:
    m = MEANS.copy()
    m[1, 0] = np.nan
    return m


def _with_inf(m: np.ndarray) -> np.ndarray:
    out = m.copy()
    out[0, 0] = np.inf
    return out


PARAM_CASES = {
    "startprob 2-D": (_with(startprob=START[None]), "startprob_ must be a non-empty vector"),
    "startprob empty": (_with(startprob=np.array([])), "startprob_ must be a non-empty"),
    "transmat shape": (_with(transmat=TRANS[:2]), r"transmat_ must be \(3, 3\)"),
    "means shape": (_with(means=MEANS[:2]), r"means_ must be \(3, n_aps\)"),
    "means no AP": (_with(means=np.zeros((3, 0)), stds=np.zeros((3, 0))), "means_ must be"),
    "stds shape": (_with(stds=STDS[:, :1]), "stds_ must have the shape of means_"),
    "startprob sum": (_with(startprob=np.array([0.5, 0.3, 0.3])), "startprob_ must sum to 1"),
    "startprob negative": (_with(startprob=np.array([1.2, -0.2, 0.0])), "non-negative"),
    "startprob nan": (_with(startprob=np.array([np.nan, 0.5, 0.5])), "finite non-negative"),
    "transmat row": (_with(transmat=TRANS + np.diag([0.0, 0.1, 0.0])), "row 1 sums to 1.1"),
    "transmat negative": (_with(transmat=np.array([[1.1, -0.1, 0.0], [0, 1, 0], [0, 0, 1]])),
                          "transmat_ must hold finite non-negative"),
    "transmat inf": (_with(transmat=np.where(np.eye(3) > 0, np.inf, 0.0)), "finite"),
    "stds zero": (_with(stds=np.where(np.eye(3, 2) > 0, 0.0, 4.0)),
                  "stds_ must be finite and positive"),
    "stds negative": (_with(stds=-STDS), "stds_ must be finite and positive"),
    "stds nan": (_with(stds=np.where(np.eye(3, 2) > 0, np.nan, 4.0)), "stds_ must be finite"),
    "means inf": (_with(means=_with_inf(MEANS)), "means_ must be finite"),
    "means partial nan": (_with(means=_bad_means_partial_nan()), "column 0 is NaN for some states"),
}


@pytest.mark.parametrize("case", list(PARAM_CASES))
def test_bad_parameters_raise(case: str) -> None:
    build, message = PARAM_CASES[case]
    with pytest.raises(GreenlocError, match=message):
        build()


def test_parameters_set_directly_are_checked_at_use() -> None:
    model = _good()
    model.transmat_ = TRANS * 2.0
    X = np.full((4, 2), -60.0)
    for call in (model.predict_proba, model.score, model.decode, model.predict,
                 model.emission_loglik):
        with pytest.raises(GreenlocError, match="transmat_ rows must sum to 1"):
            call(X)
    model.transmat_ = TRANS.tolist()  # a list is accepted and converted
    assert model.predict_proba(X).shape == (4, 3)
    assert isinstance(model.transmat_, np.ndarray) and model.transmat_.dtype == np.float64
    model.means_ = np.asfortranarray(MEANS.astype(np.int64))  # converted too
    np.testing.assert_allclose(model.predict_proba(X), _good().predict_proba(X), atol=1e-15)
    with pytest.raises(GreenlocError, match="stds_ must be a numeric array"):
        model.stds_ = "four"  # refused when set


def test_unfitted_model_raises() -> None:
    with pytest.raises(GreenlocError, match="call fit"):
        GaussianHMM().predict_proba(np.zeros((3, 2)))
    with pytest.raises(GreenlocError, match="call fit"):
        GaussianHMM().sample(3)
    assert repr(GaussianHMM()) == "GaussianHMM(unfitted)"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"min_std_db": 0.0}, "min_std_db must be positive"),
    ({"min_std_db": float("nan")}, "min_std_db must be positive"),
    ({"smoothing": -1.0}, "smoothing must be >= 0"),
    ({"min_samples": 0}, "min_samples must be >= 1"),
])
def test_bad_fit_settings_raise(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(GreenlocError, match=message):
        GaussianHMM(**kwargs)  # type: ignore[arg-type]


X_CASES = {
    "wrong number of APs": (np.zeros((5, 3)), "X has 3 APs per step but the model has 2"),
    "1-D": (np.zeros(5), r"X must be \(T, M\) or \(B, T, M\)"),
    "4-D": (np.zeros((1, 1, 5, 2)), r"X must be \(T, M\) or \(B, T, M\)"),
    "no step": (np.zeros((0, 2)), "at least one step"),
    "empty batch": (np.zeros((0, 5, 2)), "at least one step"),
    "inf": (np.array([[-50.0, np.inf]]), "X holds inf; use NaN"),
    "-inf": (np.array([[-np.inf, -50.0]]), "X holds inf"),
}


@pytest.mark.parametrize("case", list(X_CASES))
def test_bad_observations_raise(case: str) -> None:
    X, message = X_CASES[case]
    model = _good()
    for call in (model.predict_proba, model.score, model.decode, model.predict,
                 model.emission_loglik, model.score_samples):
        with pytest.raises(GreenlocError, match=message):
            call(X)


EV_CASES = {
    "wrong states": (np.zeros((5, 4)), "evidence must have the posteriors' shape"),
    "wrong steps": (np.zeros((4, 3)), r"\(1, 5, 3\), got \(4, 3\)"),
    "1-D": (np.zeros(5), "evidence must have the posteriors' shape"),
    "nan": (np.where(np.eye(5, 3) > 0, np.nan, 0.0), "never NaN or \\+inf"),
    "+inf": (np.where(np.eye(5, 3) > 0, np.inf, 0.0), "never NaN or \\+inf"),
}


@pytest.mark.parametrize("case", list(EV_CASES))
def test_bad_evidence_raises(case: str) -> None:
    ev, message = EV_CASES[case]
    model = _good()
    X = np.full((5, 2), -60.0)
    for call in (model.predict_proba, model.score, model.decode, model.emission_loglik,
                 lambda x, e: model.predict(x, "viterbi", e)):
        with pytest.raises(GreenlocError, match=message):
            call(X, ev)


def test_batch_evidence_must_match_the_batch() -> None:
    model = _good()
    X = np.full((2, 5, 2), -60.0)
    with pytest.raises(GreenlocError, match=r"\(2, 5, 3\), got \(5, 3\)"):
        model.predict_proba(X, np.zeros((5, 3)))
    with pytest.raises(GreenlocError, match=r"got \(3, 5, 3\)"):
        model.score(X, np.zeros((3, 5, 3)))
    assert model.predict_proba(X, np.zeros((2, 5, 3))).shape == (2, 5, 3)


def test_the_error_is_a_value_error() -> None:
    assert issubclass(GreenlocError, ValueError)


def test_parameters_are_checked_once_after_a_change(monkeypatch: pytest.MonkeyPatch) -> None:
    from greenloc.hmm import model as model_module

    calls: list[int] = []
    real = model_module.check_params

    def counting(*args: object) -> None:
        calls.append(1)
        real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(model_module, "check_params", counting)
    model = _good()
    assert len(calls) == 1  # from_params checks
    X = np.full((4, 2), -60.0)
    for _ in range(3):
        model.predict_proba(X)
        model.score(X)
    assert len(calls) == 1  # not on every call
    model.transmat_ = TRANS
    model.predict_proba(X)
    model.predict_proba(X)
    assert len(calls) == 2  # once after the change
    model.missing = "hear"  # a setting the check depends on
    with pytest.raises(GreenlocError, match="has no hearprob_"):
        model.predict_proba(X)


def _numpy_rules(start: np.ndarray, trans: np.ndarray, means: np.ndarray, stds: np.ndarray,
                 hear: np.ndarray) -> str | None:
    """The parameter rules in plain numpy (the reference): the first broken one's words."""
    for name, p in (("startprob_", start), ("transmat_", trans)):
        if not (p.min() >= 0.0 and p.max() < np.inf):
            return f"{name} must hold finite non-negative"
    if abs(start.sum() - 1.0) > 1e-8:
        return "startprob_ must sum to 1"
    row_err = np.abs(trans.sum(axis=1) - 1.0)
    if row_err.max() > 1e-8:
        return f"row {int(np.argmax(row_err))} sums to"
    if np.isinf(means).any():
        return "means_ must be finite"
    partial = np.isnan(means) != np.isnan(means[0])
    if partial.any():
        return f"column {int(np.flatnonzero(partial.any(axis=0))[0])} is NaN"
    if not (stds.min() > 0.0 and stds.max() < np.inf):
        return "stds_ must be finite and positive"
    used = hear[:, ~np.isnan(means[0])]
    if used.size and not (used.min() > 0.0 and used.max() < 1.0):
        return "strictly between 0 and 1"
    return None


_ODD = st.sampled_from([np.nan, np.inf, -np.inf, -0.5, 0.0, 1.0, 2.0, 1e-300])


@settings(max_examples=300, deadline=None)
@given(n=st.integers(1, 5), m=st.integers(1, 4), seed=st.integers(0, 2**32 - 1),
       spoil=st.lists(st.tuples(st.sampled_from(["start", "trans", "means", "stds", "hear"]),
                                st.integers(0, 24), _ODD), max_size=3))
def test_the_compiled_rules_say_what_the_numpy_rules_say(
        n: int, m: int, seed: int, spoil: list[tuple[str, int, float]]) -> None:
    rng = np.random.default_rng(seed)
    params = {"start": rng.dirichlet(np.ones(n)), "trans": rng.dirichlet(np.ones(n), size=n),
              "means": rng.normal(-60.0, 10.0, (n, m)), "stds": rng.uniform(1.0, 6.0, (n, m)),
              "hear": rng.uniform(0.05, 0.95, (n, m))}
    for name, where, value in spoil:
        flat = params[name].reshape(-1)
        flat[where % flat.size] = value
    expected = _numpy_rules(params["start"], params["trans"], params["means"], params["stds"],
                            params["hear"])
    if expected is None:
        GaussianHMM.from_params(params["start"], params["trans"], params["means"],
                                params["stds"], hearprob=params["hear"])
        return
    with pytest.raises(GreenlocError, match=re.escape(expected)):
        GaussianHMM.from_params(params["start"], params["trans"], params["means"],
                                params["stds"], hearprob=params["hear"])
