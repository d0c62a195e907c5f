"""Failure-rate speed model (the paper's "Q function"): P(failure | features, factor).

From rollouts at uniform speed factors with the task monitor's outcome, each
chunk is labelled (``failure_labels``): *failed* if its episode failed within
``window`` seconds of demonstration time after the chunk's start
(``0 <= failure_s - s_start <= window``). Why a window and why in
demonstration time: the monitor judges a phase at its end, so the chunks
that caused a miss are the ones that ran the last stretch before it -- a
few chunks, not the whole episode (which would blame the safe transit
before a precise phase as much as the phase) and not only the last one
(which ran only the final ~0.25 s of plan); measured in demonstration time
the same stretch of task is blamed at every speed, where robot time would
blame 4x less task at 4x.

The network sees the standardised features and ``log(factor)`` and outputs
a failure logit (binary cross-entropy). At run time ``factor(features)``
scores every candidate factor and returns the largest whose predicted
failure probability is below ``threshold`` (the smallest candidate if none
is): the threshold is chosen on held-out episodes (``rtvla train-speed
--kind failure_rate`` then ``rtvla evaluate --thresholds``).

Interface::

    labels = failure_labels(s_start, failure_s, window)
    model = train(features, factors, labels, config=FailureRateConfig(), progress=False)
    model.failure_probability(features, factors)   # (N, F), (N,) -> (N,)
    model.probabilities(features)                  # (F,) -> (C,) over model.candidates
    model.factor(features)                         # (F,) -> float
    model.with_threshold(t); model.save(path, training)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from rtvla.models.speed.mlp import NumpyMlp, SpeedMlp, fit, standardisation
from rtvla.models.speed.model_file import SpeedModelError, save_model_file
from rtvla.models.speed.regression import _as_matrix, feature_mask

DEFAULT_CANDIDATES = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)


@dataclass(frozen=True)
class FailureRateConfig:
    """hidden, epochs, lr, weight_decay, seed: the network and its training;
    window: the label window (s of demonstration time); candidates: the
    factors scored at run time; threshold: the tolerated failure probability;
    ignore: names of features (``FEATURE_NAMES``) the model must not use."""

    hidden: tuple = (32, 32)
    epochs: int = 600
    lr: float = 3e-3
    weight_decay: float = 1e-3
    seed: int = 0
    window: float = 1.5
    candidates: tuple = DEFAULT_CANDIDATES
    threshold: float = 0.1
    ignore: tuple = ()


def failure_labels(s_start, failure_s, window: float) -> np.ndarray:
    """(N,) bool: the chunk starting at demonstration time ``s_start`` is
    followed by its episode's failure (at plan time ``failure_s``, nan if the
    episode did not fail) within ``window`` s of demonstration time."""
    if not (np.isfinite(window) and window > 0):
        raise ValueError(f"failure_labels: window must be > 0 s, got {window!r}")
    s = np.asarray(s_start, float)
    f = np.asarray(failure_s, float)
    d = f - s
    return np.isfinite(d) & (d >= -1e-9) & (d <= window)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))  # the logistic function, without overflow for large |z|


def _check_settings(candidates, threshold) -> tuple:
    c = np.asarray(candidates, float)
    if c.ndim != 1 or c.size == 0 or not np.all(np.isfinite(c) & (c > 0)) or np.any(np.diff(c) <= 0):
        raise SpeedModelError(f"failure-rate model: candidates must be increasing numbers > 0, got {candidates!r}")
    if not (np.isfinite(threshold) and 0 < threshold < 1):
        raise SpeedModelError(f"failure-rate model: threshold must be in (0, 1), got {threshold!r}")
    return c, float(threshold)


class FailureRateModel:
    kind = "failure_rate"

    def __init__(self, net: SpeedMlp, hidden, candidates, threshold: float, training: dict | None = None):
        self.net = net
        self.hidden = tuple(hidden)
        self.candidates, self.threshold = _check_settings(candidates, threshold)
        self._log_c = np.log(self.candidates)
        self.training = dict(training or {})
        self._f = NumpyMlp(net)
        self._inp = np.empty((self.candidates.size, net.mean.numel()))

    def failure_probability(self, features, factors) -> np.ndarray:
        x = _as_matrix(features)
        f = np.broadcast_to(np.asarray(factors, float), (x.shape[0],))
        return _sigmoid(self._f(np.column_stack([x, np.log(f)])))

    def probabilities(self, features) -> np.ndarray:
        x = _as_matrix(features)
        inp = self._inp
        inp[:, :-1] = x[0]
        inp[:, -1] = self._log_c
        return _sigmoid(self._f(inp))

    def factor(self, features) -> float:
        ok = np.flatnonzero(self.probabilities(features) < self.threshold)
        return float(self.candidates[ok[-1]] if ok.size else self.candidates[0])

    def with_threshold(self, threshold: float) -> "FailureRateModel":
        return FailureRateModel(self.net, self.hidden, self.candidates, threshold, self.training)

    def save(self, path, training: dict | None = None):
        return save_model_file(path, self.kind, self.net, self.hidden,
                               settings={"candidates": self.candidates.tolist(), "threshold": self.threshold},
                               training={**self.training, **(training or {})})

    @classmethod
    def from_file(cls, contents: dict, net: SpeedMlp) -> "FailureRateModel":
        st = contents["settings"]
        return cls(net, contents["network"]["hidden"], st.get("candidates", ()), st.get("threshold", float("nan")),
                   contents["training"])


def train(features, factors, labels, config: FailureRateConfig = FailureRateConfig(),
          progress: bool = False) -> FailureRateModel:
    """Fit P(failure) to ``labels`` (N,) bool of chunks with ``features`` (N, F)
    run at ``factors`` (N,)."""
    x = _as_matrix(features)
    f = np.asarray(factors, float)
    y = np.asarray(labels, bool)
    if f.shape != (x.shape[0],) or y.shape != f.shape or not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"failure-rate model: factors and labels must be N = {x.shape[0]} values, factors > 0")
    inp = np.column_stack([x, np.log(f)])
    mean, std = standardisation(inp)
    net = SpeedMlp(inp.shape[1], config.hidden, mean, std, feature_mask(config.ignore, extra=1))
    bce = torch.nn.BCEWithLogitsLoss()

    def loss(out, target, w):
        return bce(out, target)
    history = fit(net, inp, y.astype(float), loss, config.epochs, config.lr, config.weight_decay, config.seed,
                  None, progress)
    return FailureRateModel(net, config.hidden, config.candidates, config.threshold,
                            {"config": dataclasses.asdict(config), "rows": int(x.shape[0]),
                             "positives": int(y.sum()), "final_loss": history[-1]})
