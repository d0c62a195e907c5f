"""Wiring for the primitive stages: cheap on every simulator step.

Two things here, both about what Drake does on *every* simulator step -- four
per servo tick with ``ArmPlant``'s 1 ms plant step:

- ``InlineBuilder`` (with ``stage_builder``): build a stage straight into the
  caller's diagram instead of as a nested diagram.
- ``concatenate`` / ``split``: ``Multiplexer`` / ``Demultiplexer`` as
  ``Selector`` s. The outputs of Drake's Multiplexer and Demultiplexer are
  invalidated by a change of time alone (they are declared with prerequisites
  that include time; see tests/test_stage_wiring.py), so every simulator step
  invalidates them and everything downstream -- the plant's ``q`` and ``v``
  outputs, the servo's sample, the logger's input -- although they only copy
  their inputs. A ``Selector`` makes the same copies and depends on its inputs
  only.

Building into the caller's diagram
----------------------------------

A ``PrimitiveDiagram`` stage (the plants, the proprio sensor, the baseline
command) normally builds its own small ``Diagram``, which the caller adds as
one subsystem. A nested diagram is not free: on every simulator step Drake
walks it as a node of its own (its next-update-time pass, its three event
collections, its context in the time propagation, its discrete-update
dispatch), ~2 us per nested diagram per step measured on our machines -- 10 %
of the closed loop with ``ArmPlant``, whose 1 ms plant step runs the diagram
four times per servo tick. So a stage can instead be given the caller's
``DiagramBuilder`` (``builder=``, ``name=``): its primitives become leaves of
the caller's diagram, named ``"<name>/<element>"``, and no sub-diagram is
made. The results are the same bit for bit (the same leaves, wired the same
way).

The stage still looks the same from outside: ``stage.diagram`` is then an
``InlineDiagram``, a stand-in that answers what callers and the stage's own
methods ask of a diagram -- ``GetInputPort`` / ``GetOutputPort`` (the leaves'
ports, for ``builder.Connect``), ``GetMyContextFromRoot`` and
``GetMutableSubsystemContext`` (resolved from the root context, since the
leaves live in the root diagram). A stage built this way has no context of its
own: ``stage.GetMyMutableContextFromRoot(root)`` is ``root`` itself, which is
what its ``set_initial_q`` then takes, and one of its ports is evaluated in the
context of the leaf that owns it:
``port.Eval(port.get_system().GetMyContextFromRoot(root))``.
"""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Selector, SelectorParams


class InlineDiagram:
    """What a stage built into a caller's builder has for ``.diagram``.

    Attributes:
        builder: the caller's ``DiagramBuilder`` the leaves were added to.
    """

    def __init__(self, builder: DiagramBuilder, name: str, inputs: dict, outputs: dict):
        self.builder = builder
        self._name = name
        self._inputs = dict(inputs)
        self._outputs = dict(outputs)

    def get_name(self) -> str:
        return self._name

    def set_name(self, name: str) -> None:
        self._name = name

    # -- ports: the leaves' own ports, in export order
    def GetInputPort(self, port_name: str):  # noqa: N802 (Drake naming)
        try:
            return self._inputs[port_name]
        except KeyError:
            raise RuntimeError(f"{self._name}: no input port named {port_name!r}; "
                               f"it has {list(self._inputs)}") from None

    def GetOutputPort(self, port_name: str):  # noqa: N802
        try:
            return self._outputs[port_name]
        except KeyError:
            raise RuntimeError(f"{self._name}: no output port named {port_name!r}; "
                               f"it has {list(self._outputs)}") from None

    def HasInputPort(self, port_name: str) -> bool:  # noqa: N802
        return port_name in self._inputs

    def HasOutputPort(self, port_name: str) -> bool:  # noqa: N802
        return port_name in self._outputs

    def num_input_ports(self) -> int:
        return len(self._inputs)

    def num_output_ports(self) -> int:
        return len(self._outputs)

    def get_input_port(self, index: int = 0):
        return list(self._inputs.values())[index]

    def get_output_port(self, index: int = 0):
        return list(self._outputs.values())[index]

    # -- contexts: the leaves are subsystems of the root diagram
    def GetMyContextFromRoot(self, root_context):  # noqa: N802
        return root_context

    def GetMyMutableContextFromRoot(self, root_context):  # noqa: N802
        return root_context

    def GetSubsystemContext(self, element, root_context):  # noqa: N802
        return element.GetMyContextFromRoot(root_context)

    def GetMutableSubsystemContext(self, element, root_context):  # noqa: N802
        return element.GetMyMutableContextFromRoot(root_context)

    def __getattr__(self, attr):
        raise AttributeError(
            f"{self._name} was built into its caller's DiagramBuilder (builder=...), so it has no Diagram "
            f"of its own and no {attr!r}; build it without builder= for a standalone diagram")


class InlineBuilder:
    """A ``DiagramBuilder`` look-alike a stage builds into: it adds the
    stage's systems to ``builder`` under ``"<name>/<element>"``, connects them
    there, records the stage's exported ports, and ``Build()`` returns the
    ``InlineDiagram`` stand-in instead of a diagram."""

    def __init__(self, builder: DiagramBuilder, name: str):
        if not name:
            raise ValueError("InlineBuilder: a stage built into a caller's builder needs a name")
        self.builder = builder
        self.name = str(name)
        self._inputs: dict = {}
        self._outputs: dict = {}

    def AddNamedSystem(self, name: str, system):  # noqa: N802
        return self.builder.AddNamedSystem(f"{self.name}/{name}", system)

    def Connect(self, source, destination) -> None:  # noqa: N802
        self.builder.Connect(source, destination)

    def ExportInput(self, port, name: str) -> None:  # noqa: N802
        # One leaf input per stage input: the stage's input is that port.
        if name in self._inputs:
            raise ValueError(f"{self.name}: input port {name!r} exported twice")
        self._inputs[name] = port

    def ExportOutput(self, port, name: str) -> None:  # noqa: N802
        if name in self._outputs:
            raise ValueError(f"{self.name}: output port {name!r} exported twice")
        self._outputs[name] = port

    def Build(self) -> InlineDiagram:  # noqa: N802
        return InlineDiagram(self.builder, self.name, self._inputs, self._outputs)


def stage_builder(builder: DiagramBuilder | None, name: str | None):
    """The builder a stage builds into: its own ``DiagramBuilder`` (standalone,
    ``builder=None``) or an ``InlineBuilder`` into ``builder`` under ``name``."""
    return DiagramBuilder() if builder is None else InlineBuilder(builder, name)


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
