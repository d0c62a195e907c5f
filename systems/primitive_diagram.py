"""PrimitiveDiagram: a stage built only from Drake's C++ systems.

Some stages (the plants, the proprio sensor, the baseline command) are small
diagrams of C++ primitives. Building them as a *Python subclass* of
``Diagram`` costs a Python trampoline check on every virtual call the
simulator makes -- about 1 us per simulator step each, measured on our
machines, which at a 1 ms plant step is a tenth of the real-time budget. So
such a stage holds a plain diagram (``builder.Build()``) in ``.diagram`` and
this class forwards Drake's usual queries to it.

Use ``stage.diagram`` where Drake needs the System itself
(``builder.AddSystem(stage.diagram)``, ``Simulator(stage.diagram)``);
``stage.GetInputPort("command")``, ``stage.CreateDefaultContext()`` and the
like work on the stage directly.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder


class PrimitiveDiagram:
    diagram: Diagram

    def _finish(self, builder: DiagramBuilder, name: str) -> None:
        self.diagram = builder.Build()
        self.diagram.set_name(name)

    def __getattr__(self, name):
        # Only called for attributes the stage itself does not have.
        if name == "diagram":
            raise AttributeError("diagram")
        return getattr(self.diagram, name)

    def GetMyContextFromRoot(self, root_context):  # noqa: N802 (Drake naming)
        return self.diagram.GetMyContextFromRoot(root_context)

    def GetMyMutableContextFromRoot(self, root_context):  # noqa: N802
        return self.diagram.GetMyMutableContextFromRoot(root_context)
