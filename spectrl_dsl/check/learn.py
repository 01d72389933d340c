"""The learning setup: ``learn { ... }`` settings against ``catalog.LEARN_SETTINGS``.

One block (E706), each key once (E705) and known (E701), of the right kind (E702) and
range (E703), and ``top_directions <= directions`` (E704).
"""

from __future__ import annotations

from .. import catalog
from ..diagnostics import did_you_mean
from ..syntax import ast
from . import kinds as K
from .common import fmt, is_int

__all__ = ["LearnMixin"]


class LearnMixin:
    """The checker's learning setup (part of ``_Checker``)."""

    def check_learn(self) -> None:
        decls: list[ast.LearnDecl] = self.module.find(ast.LearnDecl)
        for extra in decls[1:]:
            self.error("E706", "more than one 'learn' block", extra.span,
                       notes=(f"the first is at {decls[0].span}",),
                       help="put every setting in one learn { ... }")
        for index, decl in enumerate(decls):
            values: dict[str, object] = {}
            first_at: dict[str, ast.Setting] = {}
            for setting in decl.settings:
                value = self.check_setting(setting)
                if setting.key in first_at:
                    self.error("E705", f"learn setting '{setting.key}' is given twice",
                               setting.span, notes=(f"first given at {first_at[setting.key].span}",))
                    continue
                first_at[setting.key] = setting
                if value is not None:
                    values[setting.key] = value
            top = values.get("top_directions")
            directions = values.get("directions", catalog.LEARN_SETTINGS["directions"].default)
            if isinstance(top, float) and isinstance(directions, (int, float)) \
                    and top > directions:
                self.error("E704", f"top_directions ({fmt(top)}) exceeds directions "
                           f"({fmt(float(directions))})", first_at["top_directions"].span,
                           help="ARS keeps the best top_directions of the directions it "
                                "samples: top_directions <= directions"
                                + ("" if "directions" in values else
                                   f" (directions defaults to {directions})"))

    def check_setting(self, setting: ast.Setting) -> object:
        """The setting's value when valid (float, tuple of floats or word), else None."""
        spec = catalog.LEARN_SETTINGS.get(setting.key)
        with self.instance_rule("a learn setting"):
            if spec is not None and spec.kind == "word":
                return self.check_word(setting, spec)
            result = self.expr(setting.value, {})
        if spec is None:
            self.error("E701", f"unknown learn setting '{setting.key}'", setting.span,
                       help=did_you_mean(setting.key, catalog.LEARN_SETTINGS)
                       or "settings: " + ", ".join(sorted(catalog.LEARN_SETTINGS)))
            return None
        if result.kind.is_error:
            return None
        node = setting.value
        if spec.kind == "ints":
            if result.kind.tag == "number":
                values = (result.value,)
            elif result.kind.tag == "vector":
                values = result.value if isinstance(result.value, tuple) else None
            else:
                self.error("E702", f"'{setting.key}' must be an integer or a tuple of integers, "
                           f"found {K.describe(result.kind)}", node.span,
                           help=f"write e.g. {setting.key} = (30, 30)")
                return None
            if values is None or any(v is None for v in values):
                return None
            for v in values:
                if not is_int(v):
                    self.error("E702", f"'{setting.key}' must be integers, found {fmt(v)}",
                               node.span)
                    return None
                why = catalog.check_constraint(v, spec.constraint)
                if why:
                    self.error("E703", f"'{setting.key}' {why.replace('must be', 'must all be')}"
                               f", found {fmt(v)}", node.span)
                    return None
            return values
        noun = "an integer" if spec.kind == "int" else "a number"
        if result.kind.tag != "number":
            self.error("E702", f"'{setting.key}' must be {noun}, found "
                       f"{K.describe(result.kind)}", node.span,
                       help=f"the default is {fmt(spec.default)}")
            return None
        if not isinstance(result.value, float):
            return None
        if spec.kind == "int" and not is_int(result.value):
            self.error("E702", f"'{setting.key}' must be an integer, found {fmt(result.value)}",
                       node.span)
            return None
        why = catalog.check_constraint(result.value, spec.constraint)
        if why:
            self.error("E703", f"'{setting.key}' {why}, found {fmt(result.value)}", node.span,
                       help=f"the default is {fmt(spec.default)}")
            return None
        return result.value

    def check_word(self, setting: ast.Setting, spec: catalog.LearnSetting) -> object:
        """A word setting: a bare name or a string (``index`` or ``"index"``)."""
        node = setting.value
        choices = ", ".join(spec.choices)
        if isinstance(node, ast.Name):
            word = node.id
        elif isinstance(node, ast.String):
            word = node.value
        else:
            self.expr(node, {})
            self.error("E702", f"'{setting.key}' must be one of: {choices}", node.span,
                       help=f"write e.g. {setting.key} = {spec.default}")
            return None
        if spec.choices and word not in spec.choices:
            self.error("E703", f"'{setting.key}' must be one of: {choices}; found '{word}'",
                       node.span, help=did_you_mean(word, spec.choices))
            return None
        return word
