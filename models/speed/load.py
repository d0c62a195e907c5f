"""Loading a speed model by its file's kind, and the models shipped with rtvla.

``load_speed_model(path)`` -> a ``RegressionModel`` or ``FailureRateModel``
(``SpeedModelError`` naming the file if it cannot be used).
``shipped_model_path(task)``: the task's model file in the package
(``rtvla/models/speed/shipped/<task>.pt``; ``shipped/README.md`` says how
each was trained); a ``SpeedModelError`` if rtvla ships none for it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from rtvla.models.speed.failure_rate import FailureRateModel
from rtvla.models.speed.model_file import SpeedModelError, read_model_file
from rtvla.models.speed.regression import RegressionModel

_CLASSES = {"regression": RegressionModel, "failure_rate": FailureRateModel}


def load_speed_model(path):
    contents, net = read_model_file(path)
    return _CLASSES[contents["kind"]].from_file(contents, net)


def shipped_model_path(task: str) -> Path:
    path = Path(str(resources.files("rtvla.models.speed") / "shipped" / f"{task}.pt"))
    if not path.is_file():
        raise SpeedModelError(f"rtvla ships no speed model for task {task!r} (no {str(path)!r}); "
                              f"give one: speed: {{kind: learned, model: PATH}}")
    return path
