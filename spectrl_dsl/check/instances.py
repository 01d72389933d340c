"""The train and test instances: one declaration each (E415), closed, non-empty and
non-overlapping ranges of integers >= 0 (E410-E413), no test instance trained on (E414;
without ``train`` the training instances are ``catalog.DEFAULT_TRAIN``).
"""

from __future__ import annotations

import math

from ..syntax import ast
from . import kinds as K
from .common import DEFAULT_TRAIN, fmt, is_int

__all__ = ["InstancesMixin"]


class InstancesMixin:
    """The checker's train and test declarations (part of ``_Checker``)."""

    def check_instances(self) -> None:
        trains: list[ast.TrainDecl] = self.module.find(ast.TrainDecl)
        tests: list[ast.TestDecl] = self.module.find(ast.TestDecl)
        for decls, word in ((trains, "train"), (tests, "test")):
            for extra in decls[1:]:
                self.error("E415", f"more than one '{word}' declaration", extra.span,
                           notes=(f"the first is at {decls[0].span}",),
                           help=f"list all instances in one: {word} 0, 2, 4..6")
        train_sets = [self.instance_set(d, "train") for d in trains]
        test_sets = [self.instance_set(d, "test") for d in tests]
        if trains:
            train = train_sets[0]
            described = None
        else:
            train = [(lo, hi, None) for lo, hi in DEFAULT_TRAIN]
            described = ", ".join(f"{lo}..{hi}" for lo, hi in DEFAULT_TRAIN) + " (the default)"
        if not tests:
            return
        for lo, hi, node in test_sets[0]:
            for tlo, thi, _ in train:
                if max(lo, tlo) <= min(hi, thi):
                    first = max(lo, tlo)
                    last_train = max(h for _, h, _ in train)
                    self.error("E414", f"test instance {first} is also a training instance",
                               node.span,
                               help="test instances must be unseen; "
                                    + (f"no train is declared, so train is {described}; "
                                       if described else "")
                                    + f"start the test at {last_train + 1}")
                    break

    def instance_set(self, decl, word: str) -> list[tuple[float, float, ast.InstanceRange]]:
        """The checked intervals (lo, hi inclusive; hi inf when open) of a train/test."""
        out: list[tuple[float, float, ast.InstanceRange]] = []
        for rng in decl.ranges:
            start = self.instance_index(rng.start)
            stop = self.instance_index(rng.stop) if rng.stop is not None else None
            if rng.open and word == "train":
                self.error("E412", "a training range must be closed", rng.span,
                           help=f"give its last instance: train {fmt(start) if start is not None else 0}"
                                f"..{fmt(start + 5) if start is not None else 5}")
                continue
            if start is None or (rng.stop is not None and stop is None):
                continue
            if rng.open:
                hi = math.inf
            elif rng.stop is None:
                hi = start
            else:
                hi = stop
                if start > stop:
                    self.error("E411", f"the instance range {start}..{stop} is empty", rng.span,
                               help=f"ranges are inclusive and increasing: write "
                                    f"{stop}..{start}")
                    continue
            out.append((start, hi, rng))
        ordered = sorted(out, key=lambda t: (t[0], t[2].span))
        reach_hi, reach_node = -1.0, None
        for lo, hi, rng in ordered:
            if lo <= reach_hi and reach_node is not None:
                later = max(rng, reach_node, key=lambda r: r.span)
                self.error("E413", f"instance {int(lo)} is listed twice in '{word}'", later.span)
            if hi > reach_hi:
                reach_hi, reach_node = hi, rng
        return out

    def instance_index(self, node: ast.Node) -> int | None:
        with self.instance_rule("an instance index"):
            result = self.expr(node, {})
        if not K.accepts("number", result.kind):
            self.error("E201", f"an instance index must be a number, found "
                       f"{K.describe(result.kind)}", node.span)
            return None
        if not isinstance(result.value, float):
            return None
        if not is_int(result.value) or result.value < 0:
            self.error("E410", f"an instance index must be an integer >= 0, found "
                       f"{fmt(result.value)}", node.span)
            return None
        return int(result.value)
