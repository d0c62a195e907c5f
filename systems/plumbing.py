"""Plumbing for the stages built from Drake's primitives: cheap on every simulator step.

``concatenate`` / ``split``: ``Multiplexer`` / ``Demultiplexer`` as
``Selector`` s. The outputs of Drake's Multiplexer and Demultiplexer are
invalidated by a change of time alone (they are declared with prerequisites
that include time; see tests/test_stage_wiring.py), so every simulator step
invalidates them and everything downstream -- the plant's ``q`` and ``v``
outputs, the servo's sample, the logger's input -- although they only copy
their inputs. A ``Selector`` makes the same copies and depends on its inputs
only.

The stages made of primitives (the plants, the proprio sensor, the baseline
command) are ``add_*`` functions in Drake's idiom (as ``AddMultibodyPlant``):
they add their leaves to the caller's ``DiagramBuilder`` as
``"<name>/<element>"`` and return their ports, so no nested diagram is made
(a nested diagram is one more node the simulator walks on every step).
"""

from __future__ import annotations

from pydrake.systems.primitives import Selector, SelectorParams


def concatenate(sizes, input_names=None, output_name: str = "y") -> Selector:
    """A ``Selector`` that stacks its inputs (of ``sizes``) into one output,
    as ``Multiplexer(sizes)`` does, without depending on time. Input ports are
    named ``input_names`` (default ``u0, u1, ...``)."""
    sizes = [int(k) for k in sizes]
    names = list(input_names) if input_names is not None else [f"u{i}" for i in range(len(sizes))]
    if len(names) != len(sizes):
        raise ValueError(f"concatenate: {len(sizes)} sizes but {len(names)} input names")
    P = SelectorParams
    return Selector(P(
        inputs=[P.InputPortParams(name=name, size=k) for name, k in zip(names, sizes)],
        outputs=[P.OutputPortParams(name=output_name, selections=[
            P.OutputSelection(input_port_index=i, input_offset=j) for i, k in enumerate(sizes) for j in range(k)])]))


def split(sizes, output_names=None, input_name: str = "u") -> Selector:
    """A ``Selector`` that cuts its input into consecutive outputs of
    ``sizes``, as ``Demultiplexer(sizes)`` does, without depending on time.
    Output ports are named ``output_names`` (default ``y0, y1, ...``)."""
    sizes = [int(k) for k in sizes]
    names = list(output_names) if output_names is not None else [f"y{i}" for i in range(len(sizes))]
    if len(names) != len(sizes):
        raise ValueError(f"split: {len(sizes)} sizes but {len(names)} output names")
    P = SelectorParams
    offsets = [sum(sizes[:i]) for i in range(len(sizes))]
    return Selector(P(
        inputs=[P.InputPortParams(name=input_name, size=sum(sizes))],
        outputs=[P.OutputPortParams(name=name, selections=[
            P.OutputSelection(input_port_index=0, input_offset=a + j) for j in range(k)])
            for name, a, k in zip(names, offsets, sizes)]))
