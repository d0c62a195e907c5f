"""A stage made of primitives (an ``add_*`` function) as a diagram of its own, for tests."""

import dataclasses

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort


def stage_diagram(add, *args, **kwargs):
    """``add(builder, *args, **kwargs)`` into a fresh builder, every port of
    the returned ports dataclass exported under its field's name (an output
    port that another field already exports once only). Returns (diagram, ports)."""
    b = DiagramBuilder()
    ports = add(b, *args, **kwargs)
    seen = set()
    for f in dataclasses.fields(ports):
        port = getattr(ports, f.name)
        if isinstance(port, InputPort):
            b.ExportInput(port, f.name)
        elif isinstance(port, OutputPort):
            key = (port.get_system().get_name(), port.get_index())
            if key not in seen:
                seen.add(key)
                b.ExportOutput(port, f.name)
    return b.Build(), ports
