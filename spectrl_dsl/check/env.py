"""The environment: which one (E501-E503), its arguments and the env updates.

A built-in environment's parameters are checked against the catalog (unknown E504,
positional E507, twice E510, out of range E505); a ``gym("Id")`` environment's against
the spaces and attributes ``gym_info`` reads from gymnasium (E504, E506, E511, E512).
``update_env`` rules (E416, E505) are checked here too.
"""

from __future__ import annotations

from .. import catalog
from ..diagnostics import Span, did_you_mean
from ..syntax import ast
from . import kinds as K
from .common import POSITION_DIM, EnvInfo, Local, Scope, _Result, fmt
from .gym_info import gym_id_known, gym_info, registered_ids
from .help_texts import _gym_param_help

__all__ = ["EnvMixin", "_gym_id"]


class EnvMixin:
    """The checker's environment and its parameters (part of ``_Checker``)."""

    def choose_env(self) -> None:
        envs: list[ast.EnvDecl] = self.module.find(ast.EnvDecl)
        if not envs:
            self.error("E501", "the file declares no environment", Span.point(1, 1),
                       help="declare one, e.g. 'env car2d()'; built-in environments: "
                            + ", ".join(catalog.ENVIRONMENTS) + ", or gym(\"Id-v1\")")
            return
        for extra in envs[1:]:
            self.error("E502", "more than one environment is declared", extra.span,
                       notes=(f"the first is declared at {envs[0].span}",),
                       help="a file has one environment; remove this declaration")
        decl = envs[0]
        if decl.name == catalog.GYM_ENV:
            gym_id = _gym_id(decl)
            info = gym_info(gym_id) if gym_id is not None else None
            position = info.position_dim if info is not None else None
            self.env = EnvInfo("gym", None, ("obs", "position") if position else ("obs",),
                               None, position, info.obs_dim if info is not None else None,
                               info, gym_id)
        elif decl.name in catalog.ENVIRONMENTS:
            sig = catalog.ENVIRONMENTS[decl.name]
            self.env = EnvInfo(sig.name, sig, sig.quantities, sig.init_dim,
                               POSITION_DIM if "position" in sig.quantities else None,
                               sig.obs_dim)
        else:
            self.error("E503", f"unknown environment '{decl.name}'", decl.span,
                       help=did_you_mean(decl.name, [*catalog.ENVIRONMENTS, catalog.GYM_ENV])
                       or "built-in environments: " + ", ".join(catalog.ENVIRONMENTS)
                       + "; any gymnasium environment: gym(\"Id-v1\")")

    def check_env_args(self) -> None:
        for decl in self.module.find(ast.EnvDecl):
            if decl.name == catalog.GYM_ENV:
                self.check_gym_args(decl)
                continue
            sig = catalog.ENVIRONMENTS.get(decl.name)
            seen: dict[str, ast.Arg] = {}
            for position, arg in enumerate(decl.args):
                with self.instance_rule(None):
                    result = self.expr(arg.value, {})
                if arg.name is not None and self.uses_instance(arg.value, {}):
                    self.varying_env.add(arg.name)
                if sig is None:
                    continue
                if arg.name is None:
                    hint = (f"write '{sig.params[position].name} = ...'"
                            if position < len(sig.params) else
                            "parameters: " + ", ".join(sig.param_names))
                    self.error("E507", f"{sig.name}'s parameters are given by name", arg.span,
                               help=hint)
                    continue
                param = sig.param(arg.name)
                if param is None:
                    self.error("E504", f"{sig.name} has no parameter '{arg.name}'", arg.span,
                               help=did_you_mean(arg.name, sig.param_names)
                               or "parameters: " + ", ".join(sig.param_names))
                    continue
                if arg.name in seen:
                    self.error("E510", f"parameter '{arg.name}' is given twice", arg.span,
                               notes=(f"first given at {seen[arg.name].span}",))
                    continue
                seen[arg.name] = arg
                self.check_env_value(sig, param, result, arg.value)

    def check_env_value(self, sig: catalog.EnvSignature, param: catalog.ParamSpec,
                        result: _Result, node: ast.Node) -> None:
        if not K.accepts("number", result.kind):
            self.error("E201", f"{sig.name} parameter '{param.name}' must be a number, found "
                       f"{K.describe(result.kind)}", node.span)
        elif isinstance(result.value, float):
            why = catalog.check_constraint(result.value, param.constraint)
            if why:
                self.error("E505", f"{sig.name} parameter '{param.name}' {why}, found "
                           f"{fmt(result.value)}", node.span,
                           help=f"the default is {fmt(param.default)}")

    def check_gym_args(self, decl: ast.EnvDecl) -> None:
        args = decl.args
        first = args[0] if args else None
        if first is None or first.name is not None or not isinstance(first.value, ast.String):
            self.error("E506", "'gym' needs the gymnasium id as its first argument",
                       first.span if first is not None else decl.span,
                       help="write env gym(\"Pendulum-v1\", ...)")
        info = self.env.gym if self.env is not None and self.env.gym_id == _gym_id(decl) \
            else None
        gym_id = _gym_id(decl)
        if gym_id is not None and info is None and gym_id_known(gym_id) is False:
            self.error("E511", f"gymnasium has no environment '{gym_id}'", first.value.span,
                       help=did_you_mean(gym_id, registered_ids())
                       or "see the ids with gymnasium.pprint_registry()")
        seen: dict[str, ast.Arg] = {}
        for position, arg in enumerate(args):
            if position == 0 and arg.name is None and isinstance(arg.value, ast.String):
                continue
            with self.instance_rule(None):
                result = self.expr(arg.value, {})
            if arg.name is None:
                if position > 0:
                    self.error("E507", "gym environment parameters are given by name", arg.span,
                               help="write 'name = value' (the names are the attributes of "
                                    "the gymnasium environment)")
            elif arg.name in seen:
                self.error("E510", f"parameter '{arg.name}' is given twice", arg.span,
                           notes=(f"first given at {seen[arg.name].span}",))
            else:
                seen[arg.name] = arg
                if self.uses_instance(arg.value, {}):
                    self.varying_env.add(arg.name)
                if info is not None and info.resolve(arg.name) is None:
                    self.error("E504", f"gym(\"{gym_id}\") has no parameter '{arg.name}'",
                               arg.span, help=_gym_param_help(arg.name, info))
                elif not K.accepts("number", result.kind):
                    self.error("E201", f"gym parameter '{arg.name}' must be a number, found "
                               f"{K.describe(result.kind)}", arg.value.span)
        if info is not None and (info.obs_dim is None or info.action_dim is None):
            space = (f"observation space {info.obs_space}" if info.obs_dim is None
                     else f"action space {info.action_space}")
            self.error("E511", f"gym(\"{gym_id}\") has an unsupported {space}", decl.span,
                       help="spectrl trains on a Box observation space (or a Dict of Boxes) "
                            "and a Box or Discrete action space")

    def env_label(self) -> str:
        """``car2d`` or ``gym("MountainCarContinuous-v0")``."""
        if self.env.signature is None and self.env.gym_id is not None:
            return f'gym("{self.env.gym_id}")'
        return self.env.name

    def env_phrase(self) -> str:
        return "a gym environment" if self.env.signature is None else f"'{self.env.name}'"

    def env_param_names(self) -> tuple[str, ...]:
        """The parameters an env update may read: every parameter of a built-in environment;
        of a gym one, those given on the env line (the others have no value at instance 0)."""
        if self.env is None:
            return ()
        if self.env.signature is not None:
            return self.env.signature.param_names
        decl = self.module.find(ast.EnvDecl)[0]
        return tuple(a.name for a in decl.args if a.name is not None)

    def check_env_update(self, item: ast.EnvUpdate) -> None:
        sig = self.env.signature if self.env is not None else None
        if item.op != "=" and item.param not in self.defs:
            for node in item.value.walk():
                if isinstance(node, ast.Name) and node.id == item.param:
                    self.error("E101", f"'{item.param}' can only be mentioned in an '=' update",
                               node.span, help=f"write 'update_env {item.param} = "
                                               f"{item.param} {item.op[0]} ...'")
        # Every update reads the parameters' values at instance i (definitions shadow them).
        scope: Scope = {name: Local("environment parameter") for name in self.env_param_names()
                        if name not in self.defs}
        scope[item.param] = Local("environment parameter")
        result = self.expr(item.value, scope)
        param = None
        if sig is not None:
            param = sig.param(item.param)
            if param is None:
                self.error("E504", f"{sig.name} has no parameter '{item.param}'", item.span,
                           help=did_you_mean(item.param, sig.param_names)
                           or "parameters: " + ", ".join(sig.param_names))
        elif self.env is not None:
            self.check_gym_update(item)
        for node in item.value.walk():
            if isinstance(node, ast.Name) and node.id in self.varying_env \
                    and node.id != item.param and node.id in scope:
                self.error("E416", f"an update rule cannot read '{node.id}', which varies with "
                           "the instance index on the env line", node.span,
                           help=f"give '{node.id}' by update_env rules too, or write "
                                f"'{item.param}' as an expression of 'i' on the env line")
        if item.param in self.varying_env:
            self.error("E416", f"'{item.param}' already varies with the instance index on the "
                       "env line; an update_env rule would change it twice", item.span,
                       help="give the parameter either as an expression of 'i' on the env "
                            "line or by update_env rules, not both")
        if not K.accepts("number", result.kind):
            self.error("E201", f"an environment update must be a number, found "
                       f"{K.describe(result.kind)}", item.value.span)
            return
        if param is None or not isinstance(result.value, float):
            return
        if item.op == "=":
            why = catalog.check_constraint(result.value, param.constraint)
            if why:
                self.error("E505", f"{sig.name} parameter '{param.name}' {why}, found "
                           f"{fmt(result.value)}", item.value.span)
        elif item.op == "*=" and param.constraint in ("positive", "nonnegative") \
                and not result.value > 0:
            self.error("E505", f"{sig.name} parameter '{param.name}' must stay > 0; "
                       f"a factor of {fmt(result.value)} breaks it", item.value.span)

    def check_gym_update(self, item: ast.EnvUpdate) -> None:
        """A gym parameter must exist and have its instance-0 value on the env line."""
        info, gym_id = self.env.gym, self.env.gym_id
        if info is not None and info.resolve(item.param) is None:
            self.error("E504", f"gym(\"{gym_id}\") has no parameter '{item.param}'", item.span,
                       help=_gym_param_help(item.param, info))
            return
        if gym_id is None or item.param in self.env_param_names():
            return
        current = info.value(item.param) if info is not None else None
        example = fmt(current) if current is not None else "..."
        self.error("E512", f"update_env {item.param}: a gym parameter needs its value at "
                   "instance 0 on the env line", item.span,
                   help=f"write env gym(\"{gym_id}\", {item.param} = {example})"
                   + (" (gymnasium's default)" if current is not None else ""))


def _gym_id(decl: ast.EnvDecl) -> str | None:
    """The id of ``env gym("Id", ...)`` when written as its first argument."""
    first = decl.args[0] if decl.args else None
    if first is not None and first.name is None and isinstance(first.value, ast.String):
        return first.value.value
    return None
