"""plumbing: Selector stand-ins for Multiplexer / Demultiplexer that do not
depend on time."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, Multiplexer, ZeroOrderHold

from rtvla.systems.plumbing import concatenate, split


def _wire(system, inputs):
    """``system`` fed by ZeroOrderHolds of ``inputs`` (their outputs depend on
    state only); returns (system, root context)."""
    b = DiagramBuilder()
    b.AddSystem(system)
    for i, value in enumerate(inputs):
        hold = b.AddSystem(ZeroOrderHold(0.01, len(value)))
        src = b.AddSystem(ConstantVectorSource(np.zeros(len(value))))
        b.Connect(src.get_output_port(), hold.get_input_port())
        b.Connect(hold.get_output_port(), system.get_input_port(i))
    d = b.Build()
    context = d.CreateDefaultContext()
    for s, value in zip([s for s in d.GetSystems() if isinstance(s, ZeroOrderHold)], inputs):
        s.GetMyMutableContextFromRoot(context).SetDiscreteState(value)
    return context


def _outputs(system, context):
    c = system.GetMyContextFromRoot(context)
    return [system.get_output_port(i).Eval(c) for i in range(system.num_output_ports())]


def test_concatenate_is_a_multiplexer_that_does_not_depend_on_time():
    inputs = [np.array([1.0, -2.0]), np.array([3.5]), np.array([-0.0, 7.0, 1e-300])]
    cat, mux = concatenate([2, 1, 3], ["a", "b", "c"], "abc"), Multiplexer([2, 1, 3])
    assert [cat.get_input_port(i).get_name() for i in range(3)] == ["a", "b", "c"]
    assert cat.get_output_port().get_name() == "abc" and cat.get_output_port().size() == 6
    ctx_cat, ctx_mux = _wire(cat, inputs), _wire(mux, inputs)
    np.testing.assert_array_equal(_outputs(cat, ctx_cat)[0], _outputs(mux, ctx_mux)[0])
    ctx_cat.SetTime(1.0)
    ctx_mux.SetTime(1.0)
    assert not cat.get_output_port().cache_entry().is_out_of_date(cat.GetMyContextFromRoot(ctx_cat))
    # (what it replaces: a Multiplexer's output is invalidated by time alone)
    assert mux.get_output_port().cache_entry().is_out_of_date(mux.GetMyContextFromRoot(ctx_mux))


def test_split_is_a_demultiplexer_that_does_not_depend_on_time():
    x = np.array([0.1, 0.2, 0.3, -1.0, -2.0])
    sp, demux = split([3, 2], ["q", "v"]), Demultiplexer([3, 2])
    assert sp.GetOutputPort("q").size() == 3 and sp.GetOutputPort("v").size() == 2
    ctx_sp, ctx_dm = _wire(sp, [x]), _wire(demux, [x])
    for a, b in zip(_outputs(sp, ctx_sp), _outputs(demux, ctx_dm)):
        np.testing.assert_array_equal(a, b)
    ctx_sp.SetTime(1.0)
    for i in range(2):
        assert not sp.get_output_port(i).cache_entry().is_out_of_date(sp.GetMyContextFromRoot(ctx_sp))


def test_sizes_and_names_must_agree():
    with pytest.raises(ValueError, match="2 sizes but 1"):
        concatenate([1, 2], ["a"])
    with pytest.raises(ValueError, match="2 sizes but 3"):
        split([1, 2], ["a", "b", "c"])
