"""A long result table is summarised (issue 34): ``spectrl run``/``eval`` with an open range
(``--instances 4..`` or a spec's ``test 4..``) printed a row per instance, 125 of them. Above
30 rows they now print the counts, the first failure, the longest run of passes and the
instances that passed and failed as ranges; ``--no-summary`` prints every row and
``--summary`` the summary of a short table too. Checked against ``--json``'s results."""

import json
import re

import pytest

from cli_helpers import TINY_SPEC, spectrl  # noqa: I001 - tests/ on sys.path (conftest)

#: an open test range, stopped after 40 instances so that the run stays short
OPEN_SPEC = TINY_SPEC.replace("test 2..3", "test 2..").replace(
    "rollouts = 30 }", "rollouts = 10  max_open_instances = 40 }")


#: 62 instances: passes, then (far from the start) failures, in two pieces
LONG = "0..10,60..110"


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    where = tmp_path_factory.mktemp("summary")
    (where / "open.spec").write_text(OPEN_SPEC)
    assert spectrl("train", str(where / "open.spec"), "-o", str(where / "open.genrl"), "-q") == 0
    return where / "open.genrl"


def _runs(indices) -> str:
    runs = []
    for i in sorted(indices):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(f"{a}" if a == b else f"{a}..{b}" for a, b in runs) or "none"


def _results(capsys, *args) -> list[dict]:
    assert spectrl(*args, "--json", "-q") == 0
    return json.loads(capsys.readouterr().out)["results"]


def _rows(out: str) -> list[int]:
    return [int(m) for m in re.findall(r"^│\s+(\d+) │", out, flags=re.MULTILINE)]


def test_a_long_table_is_summarised_by_default(artifact, capsys):
    results = _results(capsys, "eval", str(artifact), "--instances", LONG)
    assert len(results) == 62
    assert spectrl("eval", str(artifact), "--instances", LONG, "-q") == 0
    out = capsys.readouterr().out
    assert _rows(out) == [] and "┃ instance" not in out
    passed = [r["instance"] for r in results if r["passed"]]
    failed = [r["instance"] for r in results if not r["passed"]]
    assert passed and failed   # both kinds, or the test would show little
    train = sum(r["kind"] == "train" for r in results)
    assert (f"62 instances tried ({train} train, {62 - train} unseen): {len(passed)} passed, "
            f"{len(failed)} failed") in out
    assert f"\npassed: {_runs(passed)}\n" in out and f"\nfailed: {_runs(failed)}\n" in out
    assert f"first failure: instance {min(failed)} (" in out
    assert "--no-summary prints" in out
    assert "successful train" in out   # the summary line stays


def test_no_summary_prints_every_row(artifact, capsys):
    assert spectrl("eval", str(artifact), "--instances", LONG, "--no-summary", "-q") == 0
    out = capsys.readouterr().out
    assert _rows(out) == [*range(11), *range(60, 111)] and "instances tried" not in out


def test_a_short_table_stays_a_table_unless_summary_is_asked(artifact, capsys):
    assert spectrl("eval", str(artifact), "--instances", "0..3", "-q") == 0
    assert _rows(capsys.readouterr().out) == [0, 1, 2, 3]
    assert spectrl("eval", str(artifact), "--instances", "0..3", "--summary", "-q") == 0
    out = capsys.readouterr().out
    assert _rows(out) == [] and "4 instances tried" in out


def test_the_longest_run_of_passes(artifact, capsys):
    results = _results(capsys, "eval", str(artifact), "--instances", LONG)
    passed = {r["instance"] for r in results if r["passed"]}
    runs = []   # (length, -first): the longest, the first of equal ones
    for i in sorted(passed):
        if i - 1 in passed:
            runs[-1] = (runs[-1][0] + 1, runs[-1][1])
        else:
            runs.append((1, -i))
    length, first = max(runs)
    first = -first
    assert spectrl("eval", str(artifact), "--instances", LONG, "-q") == 0
    out = capsys.readouterr().out
    text = f"{first}" if length == 1 else f"{first}..{first + length - 1}"
    assert f"longest run of passes: {text} ({length} instance" in out, out


def test_an_open_test_range_of_run_is_summarised(artifact, capsys):
    spec = artifact.with_name("open.spec")
    assert spectrl("run", str(spec), "-o", str(artifact), "-q") == 0
    out = capsys.readouterr().out
    tried = int(re.search(r"^(\d+) instances tried", out, flags=re.MULTILINE).group(1))
    assert tried > 30 and _rows(out) == [], out
    assert spectrl("run", str(spec), "-o", str(artifact), "--no-summary", "-q") == 0
    assert len(_rows(capsys.readouterr().out)) == tried
