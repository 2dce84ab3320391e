"""The docs' key tables are made from the settings models: each marked block
(``<!-- settings: NAME -->`` ... ``<!-- end settings -->``) is the table of its model,
and fails here when the model changed and the docs did not.

Regenerate the blocks with ``python tests/test_settings_docs.py``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from greenloc.controller import KEY_ALIASES, ControllerTable
from greenloc.experiments.config import SimulationConfig, ValidationConfig
from greenloc.home.deployment import Timing
from greenloc.home.entries import ENTRY_DEFAULTS, AccessPointEntry, LocationEntry, OracleEntry
from greenloc.live.config import LiveConfig
from greenloc.live.options import DEFAULT_RULE, ReplayOptions, ServeOptions
from greenloc.reestimate import PaperUpdate
from greenloc.reestimate.adaptive_settings import AdaptiveSettings
from greenloc.settings import default_text, flat_keys, flat_values, markdown_table, replace_block

ROOT = Path(__file__).resolve().parents[1]
_OLD_NAMES = {new: f"; `{old}` is read as its old name" for old, new in KEY_ALIASES.items()}
_SIMULATION_NOTES = {
    "agent": " (`q-learning`: the authors' code)",
    "method_options": " (`[simulation.method_options]`)",
    "sensitivity_dbm": " (`simulation.md`, \"Receiver sensitivity\")",
    "missing": "; here the simulated models' family: `hear` needs `sensitivity_dbm`",
    "hear_prior": " (with `missing = \"hear\"`)",
}
"""What the simulation's table says beside a key's own doc."""
_OPTION_NOTES = {
    "sync": " (`--no-sync` turns it off)",
    "answer": " (`--no-answer` turns it off)",
    "devices": " (`--device`)",
    "min_windows": " (`--bootstrap-windows`; the bootstrap's rule, without `--model`)",
    "max_seconds": " (`--bootstrap-seconds`; the bootstrap's rule, without `--model`)",
}
"""The options of serve and replay named otherwise than their keys."""


def _options_table(cls: type) -> str:
    """The table of a command's options (an optional key off by default: none)."""
    defaults = {name: "none" for name, key in flat_keys(cls).items() if key.optional}
    defaults.update({k: default_text(v) for k, v in flat_values(DEFAULT_RULE).items()})
    return markdown_table(cls, notes=_OPTION_NOTES, defaults=defaults)

_ADAPTIVE_NOTES = {
    "play_mass_cap": " (100 before issue 23: section 13)",
    "hear_room_prior": " (section 11)",
    "new_ap_readings": " (60 before issue 23)",
    "weak_weight": " (1 before issue 23)",
    "forget": " (1 before issue 23)",
    "forget_every": " (the localiser calls `elapse` after a play it does not learn from)",
    "gate": " (section 13)",
}
"""What adaptation.md's table says beside a key's own doc: the defaults' history."""
_PAPER_NOTES = {
    "weight": "; a deployment's or a study's `oracle_weight`",
    "label_mode": "; the shared `label_mode` (default soft in a deployment)",
    "min_mass": "; the shared `min_mass`",
    "emission_pseudocounts": "; the shared `emission_pseudocounts` (default 300 in a "
                             "deployment)",
}
"""What reestimation.md's table says beside a key's own doc: the shared setting that
gives it."""

TABLES: dict[tuple[str, str], Callable[[], str]] = {
    ("docs/validation.md", "ValidationConfig"):
        lambda: markdown_table(ValidationConfig, notes=_OLD_NAMES),
    ("docs/study.md", "SimulationConfig"):
        lambda: markdown_table(SimulationConfig, notes=_SIMULATION_NOTES),
    ("docs/run.md", "controller"): lambda: markdown_table(ControllerTable, notes=_OLD_NAMES),
    ("docs/live.md", "live"): lambda: markdown_table(LiveConfig),
    ("docs/live.md", "serve"): lambda: _options_table(ServeOptions),
    ("docs/live.md", "replay"): lambda: _options_table(ReplayOptions),
    ("docs/adaptation.md", "adaptive"): lambda: markdown_table(
        AdaptiveSettings, notes=_ADAPTIVE_NOTES, defaults={"offset_prior": "none (off)"}),
    ("docs/reestimation.md", "paper"): lambda: markdown_table(PaperUpdate, notes=_PAPER_NOTES),
    ("docs/format.md", "timing"): lambda: markdown_table(Timing),
    ("docs/format.md", "locations"): lambda: markdown_table(LocationEntry, defaults=ENTRY_DEFAULTS),
    ("docs/format.md", "access_points"):
        lambda: markdown_table(AccessPointEntry, defaults=ENTRY_DEFAULTS),
    ("docs/format.md", "oracles"): lambda: markdown_table(OracleEntry, defaults=ENTRY_DEFAULTS),
}
"""(doc file, block name) -> the table the block holds."""


def regenerated(doc: str, name: str) -> str:
    """The doc's text with the block ``name`` made again from its model."""
    text = (ROOT / doc).read_text(encoding="utf-8")
    return replace_block(text, name, TABLES[doc, name]())


@pytest.mark.parametrize(("doc", "name"), sorted(TABLES))
def test_docs_key_table_is_the_models(doc: str, name: str) -> None:
    text = (ROOT / doc).read_text(encoding="utf-8")
    assert regenerated(doc, name) == text, (
        f"{doc}: the {name} table differs from its model; run "
        "python tests/test_settings_docs.py")


def test_a_drifted_table_is_noticed() -> None:
    doc, name = "docs/run.md", "controller"
    text = (ROOT / doc).read_text(encoding="utf-8")
    drifted = text.replace("| learning rate |", "| the learning rate |", 1)
    assert drifted != text
    assert replace_block(drifted, name, TABLES[doc, name]()) == text


if __name__ == "__main__":
    for doc, name in TABLES:
        new = regenerated(doc, name)
        (ROOT / doc).write_text(new, encoding="utf-8")
        print(f"{doc}: {name} table written", file=sys.stderr)
