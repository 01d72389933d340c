"""The learn settings of a training: the spec's ``learn { }`` block, overrides
(``--set KEY=VALUE``) and the seed, each checked against ``catalog.LEARN_SETTINGS``.

Imports no learner (nor torch): the command line checks ``--set`` while it parses its
arguments, before anything heavy is imported (``cli/entry.py``).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping

from spectrl_dsl import catalog

__all__ = ["SettingError", "parse_override", "effective_settings"]


class SettingError(ValueError):
    """A settings override that is not a valid learn setting."""



def _coerce(key: str, value, text: str | None = None):
    spec = catalog.LEARN_SETTINGS[key]
    shown = text if text is not None else repr(value)
    if len(shown) > 40:
        shown = shown[:37] + "..."
    if spec.kind == "word":
        word = str(value).strip().strip("'\"")
        if spec.choices and word not in spec.choices:
            raise SettingError(f"'{key}' must be one of: {', '.join(spec.choices)}; found {shown}")
        return word
    if spec.kind == "ints":
        if isinstance(value, str):
            parts = [p for p in value.strip().strip("()").split(",") if p.strip()]
        else:
            parts = list(value) if isinstance(value, (tuple, list)) else [value]
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            raise SettingError(f"'{key}' must be an integer or a tuple of integers, found {shown}") from None
        if not numbers:
            raise SettingError(f"'{key}' must be an integer or a tuple of integers, found {shown}")
        for v in numbers:
            why = catalog.check_constraint(v, spec.constraint) or catalog.check_maximum(v, spec)
            if why:
                raise SettingError(f"'{key}' {why.replace('must be', 'must all be')}, found {shown}")
        return tuple(int(v) for v in numbers)
    exact = _exact_int(value) if spec.kind == "int" else None
    try:
        number = float(value) if exact is None else exact
    except (TypeError, ValueError, OverflowError):
        noun = "an integer" if spec.kind == "int" else "a number"
        raise SettingError(f"'{key}' must be {noun}, found {shown}") from None
    # The constraints look only at the low end; a proxy keeps a huge int out of float().
    low = number if exact is None else float(min(max(exact, -1), 2 ** 53))
    why = catalog.check_constraint(low, spec.constraint) or catalog.check_maximum(number, spec)
    if why:
        raise SettingError(f"'{key}' {why}, found {shown} (the default is {spec.default})")
    if spec.kind == "int":
        return int(number)
    return number


def _exact_int(value) -> int | None:
    """An integer setting's value without a detour through float (which rounds above
    2^53: two seeds would give one run); None when ``value`` is not written as an integer."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, str):
        text = value.strip().replace("_", "")
        if text.lstrip("+-").isdigit():
            if len(text) > 40:  # far beyond any maximum, and int() of it is costly
                return 10 ** 40 if not text.startswith("-") else -1
            return int(text)
    return None


def parse_override(text: str) -> tuple[str, object]:
    """``"iterations=50"`` -> ``("iterations", 50)``, checked like a ``learn { }`` setting."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SettingError(f"expected KEY=VALUE, found {text!r}")
    if key not in catalog.LEARN_SETTINGS:
        close = difflib.get_close_matches(key, list(catalog.LEARN_SETTINGS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else \
            f" (settings: {', '.join(sorted(catalog.LEARN_SETTINGS))})"
        raise SettingError(f"unknown learn setting '{key}'{hint}")
    return key, _coerce(key, raw.strip(), raw.strip())


def effective_settings(ir, overrides: Mapping[str, object] | None = None,
                       seed: int | None = None) -> dict[str, object]:
    """The spec's ``learn { }`` settings (catalog defaults filled in), then ``overrides``,
    then ``seed``; every value checked and normalised (ints, floats, tuples, words)."""
    settings = {}
    for key in catalog.LEARN_SETTINGS:
        settings[key] = _coerce(key, ir.learn.get(key, catalog.LEARN_SETTINGS[key].default))
    for key, value in (overrides or {}).items():
        if key not in catalog.LEARN_SETTINGS:
            raise SettingError(f"unknown learn setting '{key}'")
        settings[key] = _coerce(key, value)
    if seed is not None:
        settings["seed"] = _coerce("seed", seed)
    for count, steps in (("rollouts", "test_horizon"), ("edge_rollouts", "horizon")):
        if settings[count] * (settings[steps] + 1) > catalog.MAX_ROLLOUT_STATES:
            raise SettingError(f"{count} = {settings[count]} rollouts of {steps} = "
                               f"{settings[steps]} steps would hold more than "
                               f"{catalog.MAX_ROLLOUT_STATES} states; lower one of them")
    if settings["top_directions"] > settings["directions"]:
        raise SettingError(f"top_directions ({settings['top_directions']}) exceeds directions "
                           f"({settings['directions']})")
    return settings
