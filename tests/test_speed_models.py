"""Speed models: deterministic training, model files, the failure labels."""

import numpy as np
import pytest
import torch

from rtvla.models.speed import failure_rate, regression
from rtvla.models.speed.features import FEATURE_NAMES, FEATURE_VERSION
from rtvla.models.speed.load import load_speed_model
from rtvla.models.speed.model_file import SpeedModelError

F = len(FEATURE_NAMES)


def data(seed=0, n=300):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, F))
    factor = np.exp(0.3 * x[:, 1] - 0.2 * x[:, 5] + 0.5)
    return x, factor


def test_regression_training_is_deterministic_for_a_seed_and_learns():
    x, y = data()
    cfg = regression.RegressionConfig(epochs=150, seed=4)
    a, b = regression.train(x, y, cfg), regression.train(x, y, cfg)
    for (ka, va), (kb, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)
    c = regression.train(x, y, regression.RegressionConfig(epochs=150, seed=5))
    assert not np.array_equal(a.predict(x), c.predict(x))
    err = np.abs(np.log(a.predict(x)) - np.log(y))
    assert np.median(err) < 0.1 < np.median(np.abs(np.log(y) - np.log(y).mean()))


def test_a_censored_label_only_costs_a_prediction_on_its_wrong_side():
    x, y = data(n=200)
    cfg = regression.RegressionConfig(epochs=200, seed=0)
    # The same states twice: once at their factor, once at half of it -- the half marked as only a lower
    # bound (the throttle at its top) does not pull the fit down; marked exact, it does.
    xx, yy = np.vstack([x, x]), np.concatenate([y, 0.5 * y])
    side = np.concatenate([np.zeros(len(y)), np.ones(len(y))])
    censored = regression.train(xx, yy, cfg, censored=side)
    exact = regression.train(xx, yy, cfg)
    assert np.median(np.abs(np.log(censored.predict(x)) - np.log(y))) < 0.1
    assert np.median(np.log(y) - np.log(exact.predict(x))) > 0.25  # halfway to the other labels (log 2 / 2)
    upper = regression.train(xx, yy, cfg, censored=-side)  # at half, marked an upper bound: pulls down as exact
    assert np.median(np.log(y) - np.log(upper.predict(x))) > 0.25
    with pytest.raises(ValueError, match="censored"):
        regression.train(x, y, cfg, censored=np.full(len(y), 2.0))


def test_a_saved_model_loads_back_with_the_same_outputs_and_its_training(tmp_path):
    x, y = data()
    m = regression.train(x, y, regression.RegressionConfig(epochs=50))
    p = m.save(tmp_path / "m.pt", {"command": "rtvla train-speed ..."})
    back = load_speed_model(p)
    assert isinstance(back, regression.RegressionModel)
    np.testing.assert_array_equal(back.predict(x), m.predict(x))
    assert back.training["command"] == "rtvla train-speed ..." and back.training["config"]["epochs"] == 50
    labels = failure_rate.failure_labels(np.arange(300) * 0.1, np.full(300, 20.0), 3.0)
    fr = failure_rate.train(x, y, labels, failure_rate.FailureRateConfig(epochs=50, threshold=0.2))
    back = load_speed_model(fr.save(tmp_path / "f.pt"))
    assert isinstance(back, failure_rate.FailureRateModel) and back.threshold == 0.2
    np.testing.assert_array_equal(back.probabilities(x[0]), fr.probabilities(x[0]))


def test_missing_corrupt_and_mismatched_files_are_errors_naming_them(tmp_path):
    with pytest.raises(SpeedModelError, match="nothere.pt.*does not exist"):
        load_speed_model(tmp_path / "nothere.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model at all")
    with pytest.raises(SpeedModelError, match="bad.pt.*not a readable model file"):
        load_speed_model(bad)
    x, y = data()
    good = regression.train(x, y, regression.RegressionConfig(epochs=5)).save(tmp_path / "good.pt")
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(SpeedModelError, match="cut.pt"):
        load_speed_model(cut)
    contents = torch.load(good, weights_only=True)
    contents["feature_version"] = FEATURE_VERSION + 1
    torch.save(contents, tmp_path / "old.pt")
    with pytest.raises(SpeedModelError, match="old.pt.*feature version"):
        load_speed_model(tmp_path / "old.pt")
    contents["feature_version"] = FEATURE_VERSION
    contents["kind"] = "oracle"
    torch.save(contents, tmp_path / "kind.pt")
    with pytest.raises(SpeedModelError, match="kind.pt.*kind 'oracle'"):
        load_speed_model(tmp_path / "kind.pt")
    contents["kind"] = "regression"
    contents["state_dict"] = {k: v[:1] for k, v in contents["state_dict"].items()}
    torch.save(contents, tmp_path / "shape.pt")
    with pytest.raises(SpeedModelError, match="shape.pt.*do not fit"):
        load_speed_model(tmp_path / "shape.pt")
    torch.save({"some": "dict"}, tmp_path / "other.pt")
    with pytest.raises(SpeedModelError, match="other.pt.*not an rtvla speed model"):
        load_speed_model(tmp_path / "other.pt")


def test_failure_labels_mark_the_window_before_a_failure_only():
    s = np.array([0.0, 5.0, 7.0, 9.9, 10.0, 3.0])
    fail = np.array([10.0, 10.0, 10.0, 10.0, 10.0, np.nan])
    np.testing.assert_array_equal(failure_rate.failure_labels(s, fail, 3.0),
                                  [False, False, True, True, True, False])
    with pytest.raises(ValueError, match="window"):
        failure_rate.failure_labels(s, fail, 0.0)


def test_the_failure_rate_model_takes_the_largest_candidate_below_its_threshold():
    # Failure likely at high factors when feature 0 is high: learnable from data.
    rng = np.random.default_rng(1)
    n = 3000
    x = rng.normal(size=(n, F))
    f = rng.choice([1.0, 2.0, 3.0, 4.0], n)
    risk = 1 / (1 + np.exp(-(3 * x[:, 0] + 3 * (f - 2.5))))
    y = rng.random(n) < risk
    m = failure_rate.train(x, f, y, failure_rate.FailureRateConfig(epochs=400, threshold=0.2))
    safe, risky = np.zeros(F), np.zeros(F)
    safe[0], risky[0] = -2.0, 1.5
    assert m.factor(safe) > m.factor(risky)
    p = m.probabilities(safe)
    chosen = m.factor(safe)
    assert p[list(m.candidates).index(chosen)] < 0.2
    assert m.with_threshold(0.999).factor(risky) >= m.factor(risky)
