"""``genrl-ir``'s edge learner under its old name: ``learn/methods/genrl_ir.py`` is the method."""

from __future__ import annotations

from spectrl_dsl.learn.methods.genrl_ir import IRInformed, edge_row_params

__all__ = ["IRInformed", "edge_row_params"]
