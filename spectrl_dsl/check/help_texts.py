"""The help texts of the checker's diagnostics: what to write instead.

Each function returns the ``help`` line of one kind of diagnostic (or None when it has
nothing to add); ``INSTANCE_HELP`` says, per context, why the instance index cannot be
used there (E109) and ``QUANTITY_WORDS`` names the environment quantities in messages.
"""

from __future__ import annotations

from .. import catalog
from ..diagnostics import did_you_mean
from ..syntax import ast
from .gym_info import GymInfo
from .kinds import Kind

__all__ = ["QUANTITY_WORDS", "INSTANCE_HELP", "_signature", "_gym_param_help", "_ref_name",
           "_pred_help", "_declare_as_help", "_arg_help"]

#: What an environment quantity is called in messages.
QUANTITY_WORDS = {
    "position": "a position",
    "pole_angle": "a pole angle",
    "angle": "a pendulum angle",
    "tip_height": "a tip height",
    "obs": "an observation",
}


#: Where the instance index cannot be used, and why (E109).
INSTANCE_HELP = {
    "a constant": "a constant has one value for all instances; use 'i' in the pred, region, "
                  "init or env expression that needs it",
    "an update rule": "an update rule is applied once per instance and cannot read 'i'; write "
                      "the closed form where the value is used instead, e.g. "
                      "'pred g = reach((4, 5 + 0.5 * i), 1)'",
    "a repeat count": "every instance shares one abstract graph: repeat counts are constant",
    "a repeat bound": "every instance shares one abstract graph: repeat bounds are constant",
    "a spec index": "every instance shares one abstract graph: spec indices are constant "
                    "(a predicate family index may use 'i')",
    "an instance index": "train and test list instances by constant indices",
    "a learn setting": "learn settings are the same for all instances",
}


def _signature(sig: catalog.FunctionSignature) -> str:
    parts = []
    for name, kind, default in sig.params:
        parts.append(name if default is catalog.REQUIRED else f"{name} = ...")
    return f"({', '.join(parts)})"


def _gym_param_help(name: str, info: GymInfo) -> str:
    names = info.param_names
    lower = {n.lower(): n for n in names}
    close = did_you_mean(name, names) or did_you_mean(name.lower(), lower)
    listing = "its parameters: " + ", ".join(names) if names else "it has no numeric parameters"
    return f"{close} {listing}" if close else listing


def _ref_name(node: ast.Node) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Index):
        return node.name
    return None


def _pred_help(kind: Kind, node: ast.Node) -> str | None:
    name = _ref_name(node) or "..."
    if kind.tag in ("box", "ball"):
        return f"a region is not a predicate: write 'inside({name})' or 'avoid({name})'"
    if kind.tag == "vector":
        return f"a point is not a predicate: write 'reach({name}, eps)'"
    return None


def _declare_as_help(kind: Kind, name: str) -> str | None:
    if kind.tag in ("box", "ball"):
        return f"declare a region: region {name} = ..."
    if kind.tag == "pred":
        return f"declare a predicate: pred {name} = ..."
    return None


def _arg_help(func: str, expected: str, kind: Kind) -> str | None:
    if expected in ("point", "point|ball") and kind.tag == "box":
        if func == "reach":
            return "to reach a box, write 'inside(box(...))'"
        return "for the centre of a box, write 'center(box(...))'"
    if expected in ("point", "point|ball") and kind.tag == "ball" or \
            expected == "point" and kind.tag == "pred":
        return "for its centre, write 'center(...)'"
    if expected == "region" and kind.tag == "vector":
        return "for a point, write 'reach(point, eps)' or a ball: 'ball(point, radius)'"
    return None
