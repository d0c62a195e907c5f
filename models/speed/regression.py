"""Regression speed model: chunk features -> speed factor (the throttle-trained model).

Trained on chunks labelled with the speed factor they should run at (e.g.
the factor a throttle operator drove them at, labels near failures
dropped): the network predicts the log factor (a factor is a ratio: 2x and
0.5x are equally far from 1x), with a squared-error loss.

Stable interface (other modules train and deploy it)::

    model = train(features, factors, config=RegressionConfig(), sample_weight=None, progress=False)
    model.predict(features)    # (N, F) or (F,) -> (N,) factors (> 0)
    model.factor(features)     # (F,) -> float: the SpeedAdapter's per-chunk call
    model.save(path, training) # a model file (rtvla.models.speed.model_file)
    load_speed_model(path)     # rtvla.models.speed.load: back, by the file's kind

``features`` are ``rtvla.models.speed.features.chunk_features`` rows
(``FEATURE_NAMES`` order). Training is deterministic for ``config.seed``
(full-batch Adam from seeded initial weights, on CPU).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from rtvla.models.speed.features import FEATURE_NAMES
from rtvla.models.speed.mlp import NumpyMlp, SpeedMlp, fit, standardisation
from rtvla.models.speed.model_file import save_model_file


@dataclass(frozen=True)
class RegressionConfig:
    """hidden: layer widths; epochs, lr, weight_decay: Adam's; seed: the initial weights';
    ignore: names of features (``FEATURE_NAMES``) the model must not use."""

    hidden: tuple = (32, 32)
    epochs: int = 400
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0
    ignore: tuple = ()


def feature_mask(ignore, extra: int = 0) -> np.ndarray:
    """(F + extra,) 1 for each feature used, 0 for those named in ``ignore``."""
    unknown = sorted(set(ignore) - set(FEATURE_NAMES))
    if unknown:
        raise ValueError(f"speed model: ignore names unknown features {unknown} (FEATURE_NAMES: {FEATURE_NAMES})")
    return np.array([0.0 if n in ignore else 1.0 for n in FEATURE_NAMES] + [1.0] * extra)


def _as_matrix(features) -> np.ndarray:
    x = np.asarray(features, float)
    x = x[None, :] if x.ndim == 1 else x
    if x.ndim != 2 or x.shape[1] != len(FEATURE_NAMES):
        raise ValueError(f"speed model: features must be (N, {len(FEATURE_NAMES)}) (FEATURE_NAMES), "
                         f"got shape {np.shape(features)}")
    return x


class RegressionModel:
    kind = "regression"

    def __init__(self, net: SpeedMlp, hidden, training: dict | None = None):
        self.net = net
        self.hidden = tuple(hidden)
        self.training = dict(training or {})
        self._f = NumpyMlp(net)

    def predict(self, features) -> np.ndarray:
        return np.exp(self._f(_as_matrix(features)))

    def factor(self, features) -> float:
        return float(self.predict(features)[0])

    def save(self, path, training: dict | None = None):
        return save_model_file(path, self.kind, self.net, self.hidden, settings={},
                               training={**self.training, **(training or {})})

    @classmethod
    def from_file(cls, contents: dict, net: SpeedMlp) -> "RegressionModel":
        return cls(net, contents["network"]["hidden"], contents["training"])


def train(features, factors, config: RegressionConfig = RegressionConfig(), sample_weight=None,
          progress: bool = False, censored=None) -> RegressionModel:
    """Fit a ``RegressionModel`` to ``factors`` (N,) (> 0) of ``features`` (N, F).

    ``censored`` (N,) in {-1, 0, 1} or None (all 0): 1 where the label is only
    a lower bound of the wanted factor (the throttle was at its top: the person
    could not ask for more), -1 an upper bound (at its bottom); such a label
    costs only a prediction on its wrong side."""
    x = _as_matrix(features)
    y = np.asarray(factors, float)
    if y.shape != (x.shape[0],) or not np.all(np.isfinite(y) & (y > 0)):
        raise ValueError(f"speed regression: factors must be N = {x.shape[0]} finite numbers > 0")
    if sample_weight is not None:
        sample_weight = np.asarray(sample_weight, float)
        if sample_weight.shape != y.shape or np.any(sample_weight < 0):
            raise ValueError("speed regression: sample_weight must be N numbers >= 0")
    side = np.zeros(y.shape) if censored is None else np.asarray(censored, float)
    if side.shape != y.shape or not np.all(np.isin(side, (-1.0, 0.0, 1.0))):
        raise ValueError("speed regression: censored must be N values in {-1, 0, 1}")
    mean, std = standardisation(x)
    net = SpeedMlp(x.shape[1], config.hidden, mean, std, feature_mask(config.ignore))
    side_t = torch.as_tensor(side, dtype=torch.float32)

    def loss(out, target, w):
        d = out - target
        # A lower bound (1) is only wrong below it, an upper bound (-1) only above it.
        d = torch.where(side_t > 0, torch.clamp(d, max=0.0), torch.where(side_t < 0, torch.clamp(d, min=0.0), d))
        err = d ** 2
        return err.mean() if w is None else (w * err).sum() / w.sum()
    history = fit(net, x, np.log(y), loss, config.epochs, config.lr, config.weight_decay, config.seed,
                  sample_weight, progress)
    return RegressionModel(net, config.hidden, {"config": dataclasses.asdict(config), "rows": int(x.shape[0]),
                                                "final_loss": history[-1]})
