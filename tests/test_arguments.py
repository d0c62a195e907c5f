"""Constructor arguments: sizes and periods that are not whole / positive
numbers are a ValueError naming the system and the argument -- not a Drake
abort (ReferenceCommand with N = -1), std::bad_alloc (DelayedCamera with a
negative world size), a ZeroDivisionError or a silent truncation of 2.5."""

import math
import re

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from rtvla.models import arm
from rtvla.models.arguments import positive_finite, seed_list, whole_number
from rtvla.models.demo_path import generate_demo_path
from rtvla.models.inference_latency import InferenceLatency
from rtvla.models.scripted_policy import ScriptedPathPolicy
from rtvla.systems.client.chunk_executor import ChunkExecutor
from rtvla.systems.client.lag_mpc import LagMpc
from rtvla.systems.client.reference_command import add_reference_command
from rtvla.systems.plant.lag_plant import add_lag_plant
from rtvla.systems.plant.servo_effects import ServoEffects
from rtvla.systems.sensing.delayed_camera import DelayedCamera
from rtvla.systems.sensing.proprio_sensor import add_proprio_sensor
from rtvla.systems.server.async_policy import AsyncPolicy


def re_repr(value) -> str:
    return re.escape(repr(value))


@pytest.mark.parametrize("value", [0, -1, 2.5, math.nan, math.inf, True, "3", None])
def test_whole_number_refuses_what_is_not_an_integer_at_least_the_minimum(value):
    with pytest.raises(ValueError, match=rf"^Thing: size must be an integer >= 1 ticks, got {re_repr(value)}$"):
        whole_number(value, "Thing: size", 1, "ticks")


def test_whole_number_takes_integral_values_of_any_numeric_type():
    assert whole_number(3, "x", 1) == 3 and whole_number(3.0, "x", 1) == 3 and whole_number(np.int64(0), "x", 0) == 0
    assert type(whole_number(np.int32(4), "x", 1)) is int


@pytest.mark.parametrize("value", [0, -0.004, math.nan, math.inf, False, "0.004"])
def test_positive_finite_refuses(value):
    with pytest.raises(ValueError, match=rf"^Thing: period must be a finite number > 0 s, got {re_repr(value)}$"):
        positive_finite(value, "Thing: period")
    assert positive_finite(np.float64(0.004), "x") == 0.004



Q = np.zeros(6)
CASES = {
    "command N=-1 (was a Drake abort)": (lambda: add_reference_command(DiagramBuilder(), 6, -1),
                                         "ReferenceCommand: horizon N must be an integer >= 0, got -1"),
    "command N=2.5": (lambda: add_reference_command(DiagramBuilder(), 6, 2.5),
                      "ReferenceCommand: horizon N must be an integer >= 0, got 2.5"),
    "command n=0": (lambda: add_reference_command(DiagramBuilder(), 0, 3),
                    "ReferenceCommand: num_joints must be an integer >= 1, got 0"),
    "camera world -1 (was std::bad_alloc)": (lambda: DelayedCamera(-1, 30, 0.05, 0.03),
                                             "DelayedCamera: world_size must be an integer >= 1, got -1"),
    "camera world 2.5": (lambda: DelayedCamera(2.5, 30, 0.05, 0.03),
                         "DelayedCamera: world_size must be an integer >= 1, got 2.5"),
    "sensor n=2.5": (lambda: add_proprio_sensor(DiagramBuilder(), 2.5, 0.001, 0.004, 0.05),
                     "ProprioSensor: num_joints must be an integer >= 1, got 2.5"),
    "sensor period nan": (lambda: add_proprio_sensor(DiagramBuilder(), 6, 0.001, math.nan, 0.05, Q),
                          "ProprioSensor: period must be a finite number > 0 s, got nan"),
    "lag n=nan": (lambda: add_lag_plant(DiagramBuilder(), math.nan, 0.15, 0.004),
                  "LagPlant: num_joints must be an integer >= 1, got nan"),
    "executor n=2.5": (lambda: ChunkExecutor(2.5, 0.004, 5, 100, 0.1, 0.05, Q),
                       "ChunkExecutor: num_joints must be an integer >= 1, got 2.5"),
    "executor capacity 1": (lambda: ChunkExecutor(6, 0.004, 5, 1, 0.1, 0.05, Q),
                            "ChunkExecutor: capacity must be an integer >= 2 ticks, got 1"),
    "mpc n=0": (lambda: LagMpc(0, 5, 0.004), "LagMpc: num_joints must be an integer >= 1, got 0"),
    "mpc solve_every inf": (lambda: LagMpc(6, 5, 0.004, solve_every=math.inf),
                            "LagMpc: solve_every must be an integer >= 1, got inf"),
    "effects n=0": (lambda: ServoEffects(0, {}, 0.15, 0.004), "ServoEffects: num_joints must be an integer >= 1, got 0"),
    "effects sample period 0 (was ZeroDivisionError)": (
        lambda: ServoEffects(6, {}, 0.15, 0.004, sample_period=0),
        "ServoEffects: sample_period must be a finite number > 0 s, got 0"),
    "policy period 0": (lambda: AsyncPolicy(ScriptedPathPolicy(generate_demo_path(0, arm.HOME_Q, duration=2.0), 10,
                                                                0.03), 0.0, InferenceLatency()),
                        "AsyncPolicy: period must be a finite number > 0 s, got 0.0"),
    "scripted H nan": (lambda: ScriptedPathPolicy(generate_demo_path(0, arm.HOME_Q, duration=2.0), math.nan, 0.03),
                       "ScriptedPathPolicy: horizon H must be an integer >= 2, got nan"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_sizes_and_periods_name_the_system_and_the_argument(case):
    make, message = CASES[case]
    with pytest.raises(ValueError) as e:
        make()
    assert str(e.value) == message


def test_seed_lists_read_ranges_and_name_what_is_wrong():
    assert seed_list("0-2,7") == [0, 1, 2, 7]
    for text, message in (("0,,1", "an empty item"), ("", "has no values"), ("a", "not an integer"),
                          ("3-1", "is empty"), ("1,0-2", "seed 1 is given twice")):
        with pytest.raises(ValueError, match=message):
            seed_list(text, "--seeds")
