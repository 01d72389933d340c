"""The crash test: no input, however broken, makes the front end raise anything but SpecError.

Every ``examples/*.spec`` (and a few specs written here, so the test means
something before the examples exist) is mutated at random, seeded: characters
deleted, swapped and inserted, truncations, random bytes (invalid UTF-8, NUL),
token shuffles, keywords in place of names, extreme numbers.  Each mutant goes
through ``decode_source`` + ``check_source`` in-process; the only exception
allowed is ``SpecError``, whose rendering starts with a diagnostic header
(``file:line:col: error[Ennn]: ...``) and whose spans lie inside the file.
Mutants that still parse must also survive the formatter (round trip and
idempotence).  The large inputs (1 MB files, deep nesting, a 100 000-term
expression) are marked slow; a handful of mutants also go through the real
``spectrlc check`` in a subprocess (exit code 1, no traceback).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import random
import re
import subprocess
import sys
import traceback
from pathlib import Path

import pytest

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.pipeline import check_module_source, check_source, decode_source
from spectrl_dsl.syntax.format import format_source, scan_comments
from spectrl_dsl.syntax.parser import RESERVED_WORDS, parse
from example_extras import usable_examples

try:
    import spectrl_dsl.check  # noqa: F401 - check_source imports it lazily
except ImportError as err:  # pragma: no cover - only while the checker is being written
    pytestmark = pytest.mark.skip(reason=f"the checker spectrl_dsl.check cannot be imported: {err}")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = usable_examples()   # those this install can compile (tests/example_extras.py)
SEED = 20240527
HEADER = re.compile(r"^[^:]+:(\d+:\d+:)? error\[E\d{3}\]: ")

# Written for this test, so it exercises every construct even with no examples present.
INLINE_SAMPLES = {
    "inline_tower.spec": """\
# tower destacking (paper Fig. 1)
env arm2link(l1 = 10, l2 = 10)
const h = 8
pred source[j] = inside(box((12, 2 * j), (14, 2 * j + 2)))
pred target[j] = inside(box((4, 2 * j), (6, 2 * j + 2)))
task destack {
    init normal(center(source[h]), 0.3)
    spec achieve target[0]; achieve source[h - 1]
    update_pred source[j] -> source[j - 1]
    update_pred target[j] -> target[j + 1]
    update_init shift (0, -2)
}
train 0..3
test 4..7
""",
    "inline_choice.spec": """\
env car2d(noise = 0.05)
region obs = box((4, 4), (6, 6))
pred left = reach((0, 10), 1)
pred right = reach((10, 0), 1)
pred goal = reach((5, 10), 1.5) and avoid(obs)
spec leg[k] = achieve (left or right); achieve goal
task pick {
    init uniform(box((-0.5, -0.5), (0.5, 0.5)))
    spec (achieve left or achieve right); achieve goal ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
    update_pred left scale 1.1
    update_init scale 1.05
}
train 0, 2, 4..6
test 8..
learn {
    degree = 1
    directions = 30
    hidden = (30, 30)
    threshold = 0.9
}
""",
    "inline_repeat.spec": """\
env cartpole(length = 0.5)
pred up = hold_angle(0, 0.2)
spec leg[k] = achieve up ensuring up
task balance {
    spec repeat k in 0..3 { leg[k] }; repeat 2 { achieve up }
    update_env length += 0.4
    update_env masspole = 2 * masspole - 0.01
}
train 0..2
test 3..
""",
    "inline_gym.spec": """\
env gym("Pendulum-v1", g = 9.81)
pred top = above(0, 0.9) and below(1, 0.1)
task swing {
    spec achieve top ensuring true
    update_env g -= 0.5
}
""",
    # issue 13's forms: the instance index i, always, coupled env updates, flat chains
    "inline_instance_index.spec": """\
env car2d(noise = 0.05)
const h = 2
region wall = box((2, 2 + 0.5 * i), (3, 3 + 0.5 * i))
pred g[k] = reach((4 + k, 5 + 0.5 * i), 1)
task moving {
    init normal((0, 0.25 * i), 0.3)
    spec achieve g[0]; achieve g[1]; achieve g[h] or achieve g[0] ensuring avoid(wall)
}
train 0..3
test 4..
""",
    "inline_always.spec": """\
env pendulum(m = 1.0)
pred up = reach_angle(0, 0.1)
pred calm = reach_angle(0, 0.5) and reach_angle(0, 0.6) and reach_angle(0, 0.7)
task swing {
    spec achieve up; always calm or always up
    update_env m += 0.1
    update_env l = l + 0.5 * m
}
train 0..2
""",
}

#: Codes the IR builder and the instance validation may report for a file the checker passed:
#: values out of range that the checker cannot compute (a rule takes instance N out of range,
#: a box is empty only once its family index is known) and E006.
AFTER_CHECK = {"E006", "E601", "E602", "E603", "E604",
               "E607"}  # the repeat unroll limit is counted while the builder unrolls


def found_late(diagnostic) -> bool:
    """A diagnostic the checker should have reported itself (issue 13)."""
    return diagnostic.code not in AFTER_CHECK


def samples() -> list[tuple[str, str]]:
    found = [(p.name, p.read_text(encoding="utf-8")) for p in EXAMPLES]
    return found + sorted(INLINE_SAMPLES.items())


# --------------------------------------------------------------------------- the oracle


def run_front_end(data: bytes, name: str = "fuzz.spec", *, format_too: bool = True) -> None:
    """Decode and check ``data``; fail unless it passes or raises a well-formed SpecError."""
    text = None
    checked = False
    try:
        text = decode_source(data, name)
        check_module_source(text, name)
        checked = True
        # No environment probe: a mutated horizon would step it up to 100,000 times.
        check_source(text, name, probe=False)
    except SpecError as err:
        assert_well_formed(err, text, data)
        # The checker is the single place for static errors (issue 13): what it passes, the
        # builder only rejects for instance-dependent reasons.
        late = [d for d in err.diagnostics if found_late(d)]
        assert not (checked and late), \
            f"{name}: check passed but compile reported {err.render()} on {shown(data)}"
    except Exception:  # noqa: BLE001 - the point: report any other exception with its input
        pytest.fail(f"{name}: crashed on input {shown(data)}\n{traceback.format_exc()}")
    if format_too and text is not None:
        assert_formatter_survives(text, data)


def assert_well_formed(err: SpecError, text: str | None, data: bytes) -> None:
    assert err.diagnostics, f"SpecError without diagnostics on {shown(data)}"
    rendered = err.render()
    first = rendered.splitlines()[0] if rendered else ""
    assert HEADER.match(first), f"bad diagnostic header {first!r} on {shown(data)}"
    last_line = (text.count("\n") if text is not None else data.count(b"\n")) + 1
    for d in err.diagnostics:
        assert re.fullmatch(r"E\d{3}", d.code), d
        assert d.message and d.message.strip() == d.message, d
        assert 0 <= d.span.line <= last_line, f"span {d.span} outside the file: {d}"
        assert d.span.line == 0 or d.span.column >= 1, d


def assert_formatter_survives(text: str, data: bytes) -> None:
    try:
        module = parse(text)
    except SpecError:
        return
    try:
        once = format_source(text)
    except SpecError as err:  # only E006 (too deep) is acceptable from a parsed text
        assert [d.code for d in err.diagnostics] == ["E006"], err.render()
        return
    except Exception:  # noqa: BLE001
        pytest.fail(f"formatter crashed on {shown(data)}\n{traceback.format_exc()}")
    assert same_tree(parse(once), module), f"formatting changed the meaning of {shown(data)}"
    assert format_source(once) == once, f"formatting is not idempotent on {shown(data)}"
    assert sorted(c.text for c in scan_comments(once)) == \
        sorted(c.text for c in scan_comments(text)), f"a comment was lost from {shown(data)}"


def same_tree(a: object, b: object) -> bool:
    """AST equality without recursion (deep trees would overflow ``==``); spans ignored."""
    stack = [(a, b)]
    while stack:
        x, y = stack.pop()
        if type(x) is not type(y):
            return False
        if isinstance(x, tuple):
            if len(x) != len(y):
                return False
            stack.extend(zip(x, y))
        elif dataclasses.is_dataclass(x):
            stack.extend((getattr(x, f.name), getattr(y, f.name))
                         for f in dataclasses.fields(x) if f.compare)
        elif x != y or repr(x) != repr(y):  # repr: -0.0 and 0.0 are equal, not the same
            return False
    return True


def shown(data: bytes, limit: int = 400) -> str:
    return repr(data[:limit]) + (f"... ({len(data)} bytes)" if len(data) > limit else "")


# --------------------------------------------------------------------------- mutations

TOKEN = re.compile(r'"[^"\n]*"|#[^\n]*|[A-Za-z_][A-Za-z0-9_]*|\d+(?:\.\d+)?(?:[eE][+-]?\d+)?'
                   r"|\.\.|->|[+\-*]=|\s+|.", re.S)
ALPHABET = "()[]{},;=+-*/.#\"\n\t _aZ09é\x00\x7f\u2028"
EXTREME_NUMBERS = ["0", "1e999", "1e-999", "99999999999999999999999999", "0.0", "-0", "3.5e+308",
                   "2147483648", "00", "1e5"]


def _delete(rng, s):
    if not s:
        return s
    i = rng.randrange(len(s))
    return s[:i] + s[i + rng.randint(1, 8):]


def _swap(rng, s):
    if len(s) < 2:
        return s
    i, j = sorted(rng.sample(range(len(s)), 2))
    return s[:i] + s[j] + s[i + 1:j] + s[i] + s[j + 1:]


def _insert(rng, s):
    i = rng.randint(0, len(s))
    return s[:i] + rng.choice(ALPHABET) + s[i:]


def _truncate(rng, s):
    return s[:rng.randint(0, len(s))]


def _tokens(s):
    return TOKEN.findall(s)


def _shuffle_tokens(rng, s):
    toks = _tokens(s)
    if len(toks) < 2:
        return s
    i = rng.randrange(len(toks))
    j = min(len(toks), i + rng.randint(2, 12))
    window = toks[i:j]
    rng.shuffle(window)
    return "".join(toks[:i] + window + toks[j:])


def _drop_or_duplicate_token(rng, s):
    toks = [t for t in _tokens(s)]
    if not toks:
        return s
    i = rng.randrange(len(toks))
    if rng.random() < 0.5:
        del toks[i]
    else:
        toks.insert(i, toks[i])
    return "".join(toks)


def _keyword_for_name(rng, s):
    toks = _tokens(s)
    names = [k for k, t in enumerate(toks) if re.fullmatch(r"[A-Za-z_]\w*", t)]
    if not names:
        return s
    toks[rng.choice(names)] = rng.choice(sorted(RESERVED_WORDS) + ["true", "gym", "box"])
    return "".join(toks)


def _extreme_number(rng, s):
    toks = _tokens(s)
    numbers = [k for k, t in enumerate(toks) if t[:1].isdigit()]
    if not numbers:
        return s
    toks[rng.choice(numbers)] = rng.choice(EXTREME_NUMBERS)
    return "".join(toks)


def _swap_lines(rng, s):
    lines = s.split("\n")
    if len(lines) < 2:
        return s
    i, j = rng.sample(range(len(lines)), 2)
    lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines)


def _splice(rng, s):
    """A piece of the text copied elsewhere (duplicate declarations, nested blocks)."""
    if not s:
        return s
    i = rng.randrange(len(s))
    piece = s[i:i + rng.randint(1, 80)]
    k = rng.randint(0, len(s))
    return s[:k] + piece + s[k:]


TEXT_MUTATIONS = [_delete, _swap, _insert, _truncate, _shuffle_tokens, _drop_or_duplicate_token,
                  _keyword_for_name, _extreme_number, _swap_lines, _splice]


def mutate(rng: random.Random, text: str) -> bytes:
    """One to three text mutations, sometimes followed by byte-level damage."""
    for _ in range(rng.randint(1, 3)):
        text = rng.choice(TEXT_MUTATIONS)(rng, text)
    data = text.encode("utf-8")
    roll = rng.random()
    if roll < 0.08 and data:  # flip a byte: often invalid UTF-8
        i = rng.randrange(len(data))
        data = data[:i] + bytes([rng.randrange(256)]) + data[i + 1:]
    elif roll < 0.12:  # random bytes spliced in (NUL, 0xff, stray continuation bytes)
        i = rng.randint(0, len(data))
        data = data[:i] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 6))) + data[i:]
    elif roll < 0.14:
        data = b"\xef\xbb\xbf" + data  # a BOM is allowed
    return data


# --------------------------------------------------------------------------- the tests


def test_samples_are_valid():
    """The unmutated inputs pass: a mutant's diagnostic is then the mutation's doing."""
    for name, text in samples():
        check_source(text, name)
        assert_formatter_survives(text, text.encode())


@pytest.mark.parametrize("name, text", samples(), ids=[n for n, _ in samples()])
def test_random_mutations(name, text):
    rng = random.Random(f"{SEED}:{name}")
    count = max(150, 3000 // len(samples()))
    for k in range(count):
        run_front_end(mutate(rng, text), f"{Path(name).stem}-{k}.spec")


def test_random_bytes():
    rng = random.Random(SEED)
    for k in range(300):
        size = rng.choice([0, 1, 2, 5, 20, 200])
        data = bytes(rng.randrange(256) for _ in range(size))
        run_front_end(data, f"bytes-{k}.spec")
        printable = "".join(rng.choice(ALPHABET + "abcxyz0123456789<>!?@$%^&|~`'\\")
                            for _ in range(size))
        run_front_end(printable.encode(), f"chars-{k}.spec")


@pytest.mark.parametrize("data", [
    b"", b"\x00", b"\xff\xfe", b"\xef\xbb\xbf", b"const x = 1\x00", b"env car2d\n\x80\n",
    b"\n" * 1000, b"#" * 10000, b'"' * 3, b"task t {", b"}" * 50, b"]]]", b"env",
    b"spec s = achieve", b"const x = 1e999", b"test 10**3", "const x = \u00e9".encode(),
    b"const x = \t\r\n\f 1", "task t { spec achieve p }\u2028".encode(),
], ids=repr)
def test_edge_inputs(data):
    run_front_end(data)


@pytest.mark.slow
def test_one_megabyte_of_declarations():
    base = INLINE_SAMPLES["inline_choice.spec"]
    decls = []
    size, k = 0, 0
    while size < 1_000_000:
        line = (f"pred p{k} = reach(({k % 7}, {k % 11}), 0.5) and avoid(obs)  # number {k}\n"
                f"const c{k} = {k} * 0.5 + c{max(k - 1, 0)}\n")
        decls.append(line)
        size += len(line)
        k += 1
    text = base + "".join(decls)
    run_front_end(text.encode(), "big.spec", format_too=False)


@pytest.mark.slow
def test_one_megabyte_of_random_bytes():
    rng = random.Random(SEED)
    run_front_end(bytes(rng.randrange(256) for _ in range(1_000_000)), "noise.spec")
    ascii_noise = "".join(rng.choice("abc (){}[],;=+-*/.0123\n ") for _ in range(1_000_000))
    run_front_end(ascii_noise.encode(), "ascii-noise.spec")


@pytest.mark.slow
@pytest.mark.parametrize("opening, closing", [("(", ")"), ("[", "]"), ("{", "}")])
@pytest.mark.parametrize("depth", [99, 100, 101, 5000, 100_000])
def test_deeply_nested_brackets(opening, closing, depth):
    run_front_end(f"const x = {opening * depth}1{closing * depth}\n".encode())
    nested_specs = "spec s = " + "repeat 2 { " * depth + "achieve p" + " }" * depth
    run_front_end(nested_specs.encode())
    unclosed = f"const x = {opening * depth}"
    run_front_end(unclosed.encode())


@pytest.mark.slow
@pytest.mark.parametrize("template", [
    "const x = {}", "pred p = {}", "spec s = {}", "task t {{ spec {} }}", "train {}",
])
def test_100k_term_expressions(template):
    terms = {
        "const x = {}": " + ".join(["1"] * 100_000),
        "pred p = {}": " and ".join(["q"] * 100_000),
        "spec s = {}": "; ".join(["leg"] * 100_000),
        "task t {{ spec {} }}": " or ".join(["leg"] * 100_000),
        "train {}": ", ".join(str(i) for i in range(30_000)),  # flat: parses, then checked
    }[template]
    run_front_end(template.format(terms).encode(), format_too=False)


@pytest.mark.slow
@pytest.mark.parametrize("depth", [50, 200, 400])
def test_deep_but_parseable_trees(depth):
    """Trees just under the parser's limit reach the checker (which must not overflow)."""
    body = INLINE_SAMPLES["inline_choice.spec"]
    chain = " - ".join(["h"] * depth)
    run_front_end((body + f"const h = 1\nconst deep = {chain}\n").encode())
    spec = "; ".join(["achieve left"] * depth)
    run_front_end((body.replace("spec (achieve left", f"spec {spec}; (achieve left")).encode())
    neg = "-" * depth + "h"
    run_front_end((body + f"const h = 2\nconst n = {neg}\n").encode())


# --------------------------------------------------------------------------- the real CLI

_HAVE_CLI = importlib.util.find_spec("spectrl_dsl.cli.spectrlc") is not None


@pytest.mark.skipif(not _HAVE_CLI, reason="spectrl_dsl.cli.spectrlc is not written yet")
def test_cli_check_reports_mutants_without_traceback(tmp_path):
    base = INLINE_SAMPLES["inline_tower.spec"].encode()
    mutants = {
        "truncated.spec": base[: len(base) // 2],
        "bad-utf8.spec": base[:40] + b"\xff\xfe" + base[40:],
        "nul.spec": base.replace(b"const", b"con\x00st", 1),
        "keyword.spec": base.replace(b"const h", b"const spec", 1),
        "unknown.spec": base.replace(b"inside(", b"insid(", 1),
        "nested.spec": b"const x = " + b"(" * 500 + b"1" + b")" * 500,
        "deep.spec": b"const x = " + b" + ".join([b"1"] * 100_000),
    }
    for name, data in mutants.items():
        path = tmp_path / name
        path.write_bytes(data)
        result = subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.spectrlc", "check",
                                 str(path)], capture_output=True, text=True, timeout=120,
                                cwd=ROOT)
        output = result.stdout + result.stderr
        assert result.returncode == 1, f"{name}: exit {result.returncode}\n{output}"
        assert "Traceback" not in output, f"{name}:\n{output}"
        assert any(HEADER.match(line) for line in output.splitlines()), f"{name}:\n{output}"
