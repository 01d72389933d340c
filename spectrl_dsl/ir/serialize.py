"""The IR as versioned JSON (schema in docs/ir.md) and as readable text.

``dump_json(ir)`` is deterministic (sorted keys, fixed order of lists);
``load_json(dump_json(ir)) == ir``, spans and the source text included (they
are excluded from equality, but a loaded IR still points its errors into the
.spec).  ``dump_text(ir)`` is the human-readable dump (``spectrlc compile
--dump-ir``, the golden files in tests/data/golden/).
"""

from __future__ import annotations

import gc
import json

from .. import catalog
from ..diagnostics import NO_SPAN, Span
from . import symbolic as sym
from .graph import (Edge, EnvIR, EnvParam, InstanceCheck, InstanceSet, LearnSetup, TaskIR,
                    Vertex)
from .symbolic import RuleRef, expr_from_json, expr_to_json
from .terms import (DEnvDefault, DNormal, DUniform, PAnd, PAtom, POr, PRef, PTrue, SAchieve,
                    SBall, SBox, SChoice, SEnsuring, SSeq, dist_str, pred_str, spec_str)

__all__ = ["FORMAT", "VERSION", "IRFormatError", "dump_json", "load_json", "to_json_obj",
           "from_json_obj", "dump_text"]

FORMAT = "spectrl-ir"
VERSION = 1


class IRFormatError(ValueError):
    """The text is not a spectrl-ir JSON document this version can read."""


# --------------------------------------------------------------------------- encoding


def _span(s: Span):
    return None if s == NO_SPAN else [s.line, s.column, s.end_line, s.end_column]


def _unspan(data) -> Span:
    if data is None:
        return NO_SPAN
    a, b, c, d = data
    return Span(int(a), int(b), int(c), int(d))


def _expr(e, memo):
    return sym.identity_memo(memo, id(e), e, lambda: expr_to_json(e))


def _value(v, memo=None):
    if v is None:
        return None
    if isinstance(v, tuple):
        return {"vec": [_expr(x, memo) for x in v]}
    if isinstance(v, SBox):
        return {"box": {"lo": [_expr(x, memo) for x in v.lo],
                        "hi": [_expr(x, memo) for x in v.hi], "label": v.label}}
    if isinstance(v, SBall):
        return {"ball": {"center": [_expr(x, memo) for x in v.center],
                         "radius": _expr(v.radius, memo), "label": v.label}}
    return _expr(v, memo)


def _pred(p, memo=None):
    return sym.identity_memo(memo, (id(p), "pred"), p, lambda: _pred_json(p, memo))


def _pred_json(p, memo):
    if isinstance(p, PTrue):
        return {"true": {}}
    if isinstance(p, PAtom):
        return {"atom": {"kind": p.kind, "args": [[k, _value(v, memo)] for k, v in p.args],
                         "span": _span(p.span)}}
    if isinstance(p, (PAnd, POr)):
        return {"and" if isinstance(p, PAnd) else "or": [_pred(p.left, memo),
                                                          _pred(p.right, memo)]}
    if isinstance(p, PRef):
        return {"ref": {"name": p.name, "indices": [_expr(x, memo) for x in p.indices],
                        "shift": None if p.shift is None else [_expr(x, memo) for x in p.shift],
                        "scale": None if p.scale is None else _expr(p.scale, memo),
                        "body": _pred(p.body, memo), "span": _span(p.span)}}
    raise TypeError(f"not a predicate: {p!r}")


def _dist(d, memo=None):
    if isinstance(d, DUniform):
        return {"uniform": {"box": _value(d.box, memo), "span": _span(d.span)}}
    if isinstance(d, DNormal):
        return {"normal": {"mean": [_expr(x, memo) for x in d.mean],
                           "std": _expr(d.std, memo), "trunc": _expr(d.trunc, memo),
                           "span": _span(d.span)}}
    return {"env_default": {"span": _span(d.span)}}


def _spec(s, memo=None):
    if isinstance(s, SAchieve):
        return {"achieve": {"pred": _pred(s.pred, memo), "span": _span(s.span)}}
    if isinstance(s, SEnsuring):
        return {"ensuring": {"spec": _spec(s.spec, memo), "pred": _pred(s.pred, memo),
                             "span": _span(s.span)}}
    tag = "seq" if isinstance(s, SSeq) else "choice"
    return {tag: {"parts": [_spec(p, memo) for p in s.parts], "span": _span(s.span)}}


def _rules(rules) -> list[str]:
    return [r.text for r in rules]


def _learn_value(v):
    return list(v) if isinstance(v, tuple) else v


def to_json_obj(ir: TaskIR) -> dict:
    """The JSON document of ``ir`` as Python data."""
    return _json_obj(ir, None)


def _json_obj(ir: TaskIR, memo: dict | None) -> dict:
    """``to_json_obj``.  With a ``memo`` (``dump_json``), each expression and predicate
    object is encoded once, by ``id`` (the object kept beside its value, so its id stays its
    own), and its value shared wherever the IR shares the object: the same JSON text, half
    the time to build it; the shared values must not be mutated, so only ``dump_json``,
    which encodes them at once, passes one."""
    table: dict[str, Span] = {}

    def note(rules):
        for r in rules:
            table.setdefault(r.text, r.span)

    for p in ir.env.params:
        note(p.rules)
    for c in ir.checks:
        note(c.rules)
        for it in sym.iterates(c.expr):
            note(it.rules)
    return {
        "format": FORMAT,
        "version": VERSION,
        "task": ir.name,
        "span": _span(ir.span),
        "filename": ir.filename,
        "source": ir.source,
        "env": {"name": ir.env.name, "gym_id": ir.env.gym_id, "span": _span(ir.env.span),
                "params": [{"name": p.name, "base": _expr(p.base, memo),
                            "value": _expr(p.value, memo), "constraint": p.constraint,
                            "rules": _rules(p.rules), "span": _span(p.span)}
                           for p in ir.env.params]},
        "vertices": [{"id": v.id, "region": _pred(v.region, memo),
                      "final_safety": (None if v.final_safety is None
                                       else _pred(v.final_safety, memo)),
                      "span": _span(v.span)} for v in ir.vertices],
        "edges": [{"source": e.source, "dest": e.dest, "target": _pred(e.target, memo),
                   "safety": _pred(e.safety, memo), "span": _span(e.span)} for e in ir.edges],
        "initial": ir.initial,
        "finals": list(ir.finals),
        "init": _dist(ir.init, memo),
        "spec": _spec(ir.spec, memo),
        "learn": {"settings": [[k, _learn_value(v)] for k, v in ir.learn.settings],
                  "explicit": list(ir.learn.explicit), "span": _span(ir.learn.span)},
        "train": {"ranges": [list(r) for r in ir.train.ranges], "span": _span(ir.train.span)},
        "test": {"ranges": [list(r) for r in ir.test.ranges], "span": _span(ir.test.span)},
        "checks": [{"code": c.code, "what": c.what, "expr": _expr(c.expr, memo),
                    "constraint": c.constraint, "rules": _rules(c.rules), "span": _span(c.span)}
                   for c in ir.checks],
        "rules": [{"text": t, "span": _span(s)} for t, s in sorted(table.items())],
    }


def dump_json(ir: TaskIR) -> str:
    """The IR as JSON text: deterministic (sorted keys), compact, one trailing newline.

    Compact so that the C encoder runs (an indented dump of a 1,000-edge IR takes
    ten times longer); ``python -m json.tool FILE`` pretty-prints it.
    """
    paused = gc.isenabled()
    gc.disable()  # many small objects, no cycles: see build_ir
    try:
        return json.dumps(_json_obj(ir, {}), sort_keys=True, separators=(",", ":"),
                          ensure_ascii=False, allow_nan=False) + "\n"
    finally:
        if paused:
            gc.enable()


# --------------------------------------------------------------------------- decoding


class _Decoder:
    def __init__(self, rule_spans: dict[str, Span]):
        self.spans = rule_spans

    def expr(self, d):
        return expr_from_json(d, self.spans)

    def vec(self, d):
        return tuple(self.expr(x) for x in d)

    def rules(self, d):
        return tuple(RuleRef(t, self.spans.get(t, NO_SPAN)) for t in d)

    def value(self, d):
        if d is None:
            return None
        if "vec" in d:
            return self.vec(d["vec"])
        if "box" in d:
            b = d["box"]
            return SBox(self.vec(b["lo"]), self.vec(b["hi"]), b.get("label"))
        if "ball" in d:
            b = d["ball"]
            return SBall(self.vec(b["center"]), self.expr(b["radius"]), b.get("label"))
        return self.expr(d)

    def pred(self, d):
        (tag, body), = d.items()
        if tag == "true":
            return PTrue()
        if tag == "atom":
            return PAtom(body["kind"], tuple((k, self.value(v)) for k, v in body["args"]),
                         span=_unspan(body.get("span")))
        if tag in ("and", "or"):
            cls = PAnd if tag == "and" else POr
            return cls(self.pred(body[0]), self.pred(body[1]))
        if tag == "ref":
            return PRef(body["name"], self.vec(body["indices"]),
                        None if body["shift"] is None else self.vec(body["shift"]),
                        None if body["scale"] is None else self.expr(body["scale"]),
                        self.pred(body["body"]), span=_unspan(body.get("span")))
        raise IRFormatError(f"unknown predicate tag {tag!r}")

    def dist(self, d):
        (tag, body), = d.items()
        span = _unspan(body.get("span"))
        if tag == "uniform":
            return DUniform(self.value(body["box"]), span=span)
        if tag == "normal":
            return DNormal(self.vec(body["mean"]), self.expr(body["std"]),
                           self.expr(body["trunc"]), span=span)
        if tag == "env_default":
            return DEnvDefault(span=span)
        raise IRFormatError(f"unknown distribution tag {tag!r}")

    def spec(self, d):
        (tag, body), = d.items()
        span = _unspan(body.get("span"))
        if tag == "achieve":
            return SAchieve(self.pred(body["pred"]), span=span)
        if tag == "ensuring":
            return SEnsuring(self.spec(body["spec"]), self.pred(body["pred"]), span=span)
        if tag in ("seq", "choice"):
            cls = SSeq if tag == "seq" else SChoice
            return cls(tuple(self.spec(p) for p in body["parts"]), span=span)
        raise IRFormatError(f"unknown spec tag {tag!r}")

    def instances(self, d) -> InstanceSet:
        return InstanceSet(tuple((int(a), None if b is None else int(b)) for a, b in d["ranges"]),
                           span=_unspan(d.get("span")))

    def learn(self, d) -> LearnSetup:
        out = []
        for key, value in d["settings"]:
            spec = catalog.LEARN_SETTINGS.get(key)
            if isinstance(value, list) or (spec is not None and spec.kind == "ints"):
                value = tuple(value) if isinstance(value, list) else (value,)
            out.append((key, value))
        return LearnSetup(tuple(out), tuple(d["explicit"]), span=_unspan(d.get("span")))


def from_json_obj(data) -> TaskIR:
    """The IR of a parsed JSON document; ``IRFormatError`` when it is not one."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise IRFormatError(f"not a {FORMAT} document (no \"format\": \"{FORMAT}\")")
    if data.get("version") != VERSION:
        raise IRFormatError(f"{FORMAT} version {data.get('version')!r} is not supported "
                            f"(this is version {VERSION}); recompile the .spec file")
    try:
        dec = _Decoder({r["text"]: _unspan(r["span"]) for r in data["rules"]})
        env = data["env"]
        params = tuple(EnvParam(p["name"], dec.expr(p["base"]), dec.expr(p["value"]),
                                p["constraint"], dec.rules(p["rules"]),
                                span=_unspan(p.get("span"))) for p in env["params"])
        vertices = tuple(Vertex(v["id"], dec.pred(v["region"]),
                                None if v["final_safety"] is None else dec.pred(v["final_safety"]),
                                span=_unspan(v.get("span"))) for v in data["vertices"])
        edges = tuple(Edge(e["source"], e["dest"], dec.pred(e["target"]), dec.pred(e["safety"]),
                           span=_unspan(e.get("span"))) for e in data["edges"])
        checks = tuple(InstanceCheck(c["code"], c["what"], dec.expr(c["expr"]), c["constraint"],
                                     dec.rules(c["rules"]), span=_unspan(c.get("span")))
                       for c in data["checks"])
        return TaskIR(
            data["task"], EnvIR(env["name"], env["gym_id"], params, span=_unspan(env.get("span"))),
            vertices, edges, data["initial"], tuple(data["finals"]), dec.dist(data["init"]),
            dec.spec(data["spec"]), dec.learn(data["learn"]), dec.instances(data["train"]),
            dec.instances(data["test"]), checks, span=_unspan(data.get("span")),
            source=data.get("source"), filename=data.get("filename") or "<input>")
    except IRFormatError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise IRFormatError(f"malformed {FORMAT} document: {type(err).__name__}: {err}") from None


def load_json(text: str) -> TaskIR:
    """The IR of ``dump_json``'s output (equal to the original)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise IRFormatError(f"not JSON: {err}") from None
    return from_json_obj(data)


# --------------------------------------------------------------------------- text dump


def _phrase(constraint: str) -> str:
    return {"int>=0": "integer >= 0", "int>=1": "integer >= 1", "positive": "> 0",
            "nonnegative": ">= 0", "unit": "in (0, 1]", "prob": "in [0, 1]",
            "any": "finite"}.get(constraint, constraint)


def dump_text(ir: TaskIR) -> str:
    """A readable dump: vertices, edges (target, safety), finals, init, environment,
    instance-dependent parameters in closed form, per-instance checks, instances."""
    out = [f"task {ir.name}"]
    env = ir.env.name + (f'("{ir.env.gym_id}")' if ir.env.gym_id else "")
    out.append(f"env {env}")
    for p in ir.env.params:
        line = f"  {p.name} = {sym.to_str(sym.closed_view(p.value))}"
        if p.rules:
            line += "    # " + "; ".join(r.text for r in p.rules)
        out.append(line)
    memo: dict = {}  # terms.Memo: each shared expression printed once
    out.append(f"init {dist_str(ir.init, memo)}")
    out.append(f"spec {spec_str(ir.spec)}")
    out.append(f"vertices ({len(ir.vertices)}), initial {ir.initial}, "
               f"finals {', '.join(ir.finals)}")
    for v in ir.vertices:
        tag = "initial" if v.id == ir.initial else ("final" if v.final else "")
        line = f"  {v.id:<4} {tag:<7} region {pred_str(v.region, memo=memo)}"
        if v.final:
            line += f"; keeps {pred_str(v.final_safety, memo=memo)}"
        out.append(line.rstrip())
    out.append(f"edges ({len(ir.edges)}), paths {ir.path_count_text()}")
    for e in ir.edges:
        out.append(f"  {e.source} -> {e.dest}")
        out.append(f"    target {pred_str(e.target, memo=memo)}")
        out.append(f"    safety {pred_str(e.safety, memo=memo)}")
    params = ir.instance_parameters()
    out.append("instance-dependent" + ("" if params else ": none"))
    for label, text in params:
        out.append(f"  {label} = {text}")
    if ir.checks:
        out.append("checks")
        for c in ir.checks:
            rules = "; ".join(r.text for r in c.rules)
            out.append(f"  {c.code} {c.what}: {_phrase(c.constraint)}"
                       + (f"    # {rules}" if rules else ""))
    out.append(f"train {ir.train}")
    out.append(f"test {ir.test}")
    if ir.learn.explicit:
        out.append("learn " + ", ".join(f"{k} = {ir.learn[k]!r}" for k in ir.learn.explicit))
    return "\n".join(out) + "\n"
