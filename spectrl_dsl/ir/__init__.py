"""The IR: the abstract graph of an inductive task, symbolic in the instance index.

Public surface: ``build_ir`` (checked AST -> ``TaskIR``), ``instantiate`` (``TaskIR``, i ->
``Instance``), ``dump_json`` / ``load_json`` / ``dump_text``.  See docs/ir.md.
"""

from .build import build_ir
from .graph import Edge, EnvIR, EnvParam, InstanceCheck, InstanceSet, LearnSetup, TaskIR, Vertex
from .instantiate import Instance, InstanceEdge, InstanceVertex, instantiate, instantiate_at
from .serialize import IRFormatError, dump_json, dump_text, load_json

__all__ = [
    "build_ir", "instantiate", "instantiate_at", "dump_json", "load_json", "dump_text", "IRFormatError",
    "TaskIR", "Vertex", "Edge", "EnvIR", "EnvParam", "InstanceSet", "LearnSetup",
    "InstanceCheck", "Instance", "InstanceVertex", "InstanceEdge",
]
