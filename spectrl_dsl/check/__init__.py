"""Semantic checks of a parsed .spec module: names, kinds, arities, values, structure.

``check_module(module)`` returns every diagnostic it finds (codes E1xx names
and scopes, E2xx kinds and arity, E3xx numeric values, E4xx task structure,
update rules and instances, E5xx environment, E7xx learning setup; see
docs/diagnostics.md).  ``spectrl_dsl.pipeline.check_source`` runs it after
parsing and raises ``SpecError`` when any of them is an error.

Decisions the checker enforces (also in docs/diagnostics.md):

* top-level definitions may come in any order; cycles are errors (E106);
* names are never shadowed: family parameters, repeat variables and rule
  parameters must be fresh (E107), built-in names cannot be redefined (E108);
  the one exception is ``i``, the instance index, which a definition or
  parameter of that name shadows; ``i`` is a number in predicate, region,
  init and env expressions and an error elsewhere (E109);
* a ``gym("Id")`` environment registered in gymnasium is made once
  (``gym_info``) to check its parameters and spaces (E504, E304, E511, E512);
* several update rules for the same target are allowed and compose in
  source order;
* a test instance that is also a training instance is an error (E414);
  without a ``train`` declaration the training instances are 0..5.
"""

from .checker import DEFAULT_TRAIN, POSITION_DIM, check_module
from .kinds import Kind

__all__ = ["check_module", "Kind", "DEFAULT_TRAIN", "POSITION_DIM"]
