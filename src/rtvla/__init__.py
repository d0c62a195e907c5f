"""rtvla: run VLA-driven robot arms fast, smooth and accurate.

Subpackages (each a top-level folder of the repository, docs/design.md, Layout):

- ``rtvla.systems``  one Drake LeafSystem (or plant builder) per file
- ``rtvla.diagrams`` scenario dataclasses and the builders that wire systems
- ``rtvla.models``   the arm description and identified parameters
- ``rtvla.analysis`` post-processing, summaries and benchmarks
"""

__version__ = "0.1.0"
