"""The adaptive localiser: current model, decoding, learning from oracles, its state
file, the fit it starts from and the model folder that holds it."""

from greenloc.localiser.core import (
    DECODERS,
    AdaptiveLocaliser,
    Decoder,
    PlayOutcome,
    posterior_of,
)
from greenloc.localiser.fitting import (
    SOURCES,
    WEAK_MODELS,
    FitSettings,
    LocationEvidence,
    StartingModel,
    fit_model_family,
    fit_starting_model,
    fit_weak_sensors,
    stay_reliability,
    weak_reliability,
)
from greenloc.localiser.folder import (
    MODEL_INFO_FILE,
    WEAK_TABLE_FILE,
    ModelFolder,
    load_model_folder,
    save_model_folder,
)
from greenloc.localiser.online import OnlineEstimate
from greenloc.localiser.state import (
    STATE_FILE,
    LocaliserState,
    load_state,
    save_state,
)

__all__ = ["DECODERS", "MODEL_INFO_FILE", "SOURCES", "STATE_FILE", "WEAK_MODELS",
           "WEAK_TABLE_FILE", "AdaptiveLocaliser", "Decoder", "FitSettings", "LocaliserState",
           "LocationEvidence", "ModelFolder", "OnlineEstimate",
           "PlayOutcome", "StartingModel", "fit_model_family", "fit_starting_model",
           "fit_weak_sensors", "load_model_folder", "load_state", "posterior_of",
           "save_model_folder", "save_state", "stay_reliability", "weak_reliability"]
