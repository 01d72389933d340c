"""Bench protocols: ``ours`` (each spec as written) and ``paper`` (the GenRL paper's setup).

    jobs = default_suite(("genrl",), seeds=3)                # protocol "ours"
    jobs = paper_jobs(jobs, budgets=(200, 600, 1000))        # protocol "paper"
    print(describe_jobs(jobs))                               # the plan (spectrl bench --dry-run)

``ours`` trains every job on the spec's own ``train`` set at the spec's own settings and calls
the spec's ``test`` set unseen (``spectrl_dsl.suite``).

``paper`` compares like for like with the numbers the paper reports for GenRL:

* **Training rounds.** The authors' public code (VigneshS10/GenRL, e287607; REFERENCE.md
  section 8) trains kappa on rounds ``range(start, h, jump)`` + 1 with ``-h 10`` and jump 2
  (``spectrl/rl/ars.py``, ``ars_delta``: ``for i in range(start, train_nrounds, jump)``,
  ``round_num = i + 1``) beside the base round 0: rounds {0, 1, 3, 5, 7, 9}, |T| = 6, so the
  paper's "unseen" rounds 2, 4, 6 and 8 are interpolation. :func:`paper_train_rounds` gives
  the first |T| rounds of 0, 1, 3, 5, ... for the spec's own |T| (6 for Car2D; 5 for classic
  control, where the paper states |T| = 5 and the code ``-h 10``: our reading keeps |T|). The
  two-link arm is the exception: the paper trains on the top four blocks and tests on the
  bottom four ("we trained a policy generator for the robot on picking and placing the first
  four blocks ... pick-n-place of the bottom four blocks are shown in red", section 1), so its
  rounds stay the spec's ``train 0..3``.
* **Unseen instances.** Appendix, "Testing Methodology for Successful Unseen Tasks": "we
  iterate over each inductive task instance T_i that is not included in T. For each task, we
  increment the index i and check the success probability of the task. ... We continue this
  process until we encounter five consecutive indices where the success probability is below
  0.9." Here the unseen set is every index of the spec's ``train`` and ``test`` sets that is
  not a training round (:func:`paper_sets`), in increasing index: Car2D's ``train 0..5`` and
  ``test 6..`` give the open range 2.. without the rounds (2, 4, 6, 8, 10, 11, ...), tried until
  five consecutive failures (the training rounds in between are skipped, not counted).
* **Iteration budgets.** The appendix tables report the unseen count after 200, 400, 600, 800
  and 1000 iterations ("The number in boldface under Iterations represents the best
  generalization for the benchmark", captions of appendix Tables 3-6; the classic-control
  table uses 100-500: "No. of successful Unseen task instances for OpenAI Gym Classic Control
  experiments"), and the main text says "We report the median of five runs" (section 6). A
  budget sets both ``iterations`` (each base edge policy's ARS) and ``kappa_iterations``
  (each edge's kappa ARS); every budget is an independent job (the step-size decay depends on
  the total). :func:`best_budget` is the paper's statistic as its tables read: the median
  over seeds at each budget, then the best budget (ties: the smaller one).
  :func:`best_per_seed` is the other reading: each seed's best budget, then the median of
  those (never lower). The report shows both.

What this protocol does not reproduce (REFERENCE.md section 8): the code's hand-placed start
states, its hard-coded choice branches, its shared-direction kappa ARS and its evaluation's
slips. It reuses our GenRL (``learn/``) at our defaults but for the two iteration counts.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Iterable, Sequence

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.ir.graph import InstanceSet

__all__ = ["PROTOCOLS", "DEFAULT_PROTOCOL", "PAPER_BUDGETS", "PAPER_CLASSIC_BUDGETS",
           "BUDGET_SETTINGS", "PaperPlan", "paper_train_rounds", "paper_plan", "paper_sets",
           "with_training", "paper_jobs", "best_per_seed", "best_budget", "budget_medians",
           "describe_jobs", "protocol_cell"]

PROTOCOLS = ("ours", "paper")
DEFAULT_PROTOCOL = "ours"

#: The appendix tables' iteration counts (Tables 3-6, |T| = 6).
PAPER_BUDGETS = (200, 400, 600, 800, 1000)
#: The classic-control table's (appendix, "OpenAI Gym Classic Control", |T| = 5).
PAPER_CLASSIC_BUDGETS = (100, 200, 300, 400, 500)
#: The environments of that table.
CLASSIC_CONTROL = ("acrobot", "cartpole", "pendulum")
#: Environments whose paper training set is the spec's own first |T| instances.
CONTIGUOUS_TRAINING = {"arm2link": "the paper trains on the top four blocks (section 1)"}
#: The learn settings one budget sets.
BUDGET_SETTINGS = ("iterations", "kappa_iterations")


@dataclasses.dataclass(frozen=True)
class PaperPlan:
    """What the paper protocol does with one spec: its training rounds, its budgets, why."""

    train: tuple[int, ...]
    budgets: tuple[int, ...]
    why: str


def paper_train_rounds(n: int) -> tuple[int, ...]:
    """The first ``n`` of the code's rounds 0, 1, 3, 5, 7, 9, ... (base round, then jump 2)."""
    if n < 1:
        raise ValueError(f"a training set has at least one instance, got {n}")
    return (0,) + tuple(range(1, 2 * (n - 1), 2))


def paper_plan(ir) -> PaperPlan:
    """The paper protocol's plan for the compiled spec ``ir`` (see the module docstring)."""
    own = tuple(sorted(ir.train.indices()))
    env = ir.env.name
    budgets = PAPER_CLASSIC_BUDGETS if env in CLASSIC_CONTROL else PAPER_BUDGETS
    if env in CONTIGUOUS_TRAINING:
        return PaperPlan(own, budgets, CONTIGUOUS_TRAINING[env])
    return PaperPlan(paper_train_rounds(len(own)), budgets,
                     f"rounds 0, 1, 3, 5, ... (the code's jump 2) for |T| = {len(own)}")


def _merged(ranges: Iterable[tuple[int, int | None]]) -> list[tuple[int, int | None]]:
    out: list[list] = []
    for a, b in sorted(ranges, key=lambda r: r[0]):
        if out and (out[-1][1] is None or a <= out[-1][1] + 1):
            if out[-1][1] is not None:
                out[-1][1] = None if b is None else max(out[-1][1], b)
            continue
        out.append([a, b])
    return [(a, b) for a, b in out]


def paper_sets(ir, train: Sequence[int]):
    """``(train, test)`` instance sets (``ir.graph.InstanceSet``) for the training rounds
    ``train``: the test set is every index of the spec's ``train`` and ``test`` sets that is
    not a round, as ranges that start past the rounds (an open range stays open; the rounds
    inside a range are skipped by the evaluation, which evaluates them first)."""
    rounds = set(int(i) for i in train)
    test = []
    for a, b in _merged(list(ir.train.ranges) + list(ir.test.ranges)):
        while a in rounds and (b is None or a <= b):
            a += 1
        if b is None or a <= b:
            test.append((a, b))
    return InstanceSet(tuple((i, i) for i in sorted(rounds))), InstanceSet(tuple(test))


def with_training(ir, train: Sequence[int]):
    """``ir`` trained on ``train`` and tested on the rest (:func:`paper_sets`), its instances
    checked as the compiler checks a spec's (``pipeline.validate_instances``: a round the
    update rules cannot build is a ``SpecError``). The IR is serialised into the artifact,
    so the artifact records these sets; ``ir.source`` stays the spec's text."""
    from spectrl_dsl.pipeline import validate_instances

    train_set, test_set = paper_sets(ir, train)
    out = dataclasses.replace(ir, train=train_set, test=test_set)
    validate_instances(out, ir.source, ir.filename)
    return out


def paper_jobs(jobs: Sequence, budgets: Sequence[int] | None = None) -> list:
    """Each job of ``jobs`` (protocol ``ours``) as one paper-protocol job per budget (``budgets``,
    default the paper's for its row: :func:`paper_plan`), in the order job x budget. The budget
    replaces ``iterations`` and ``kappa_iterations`` in the job's overrides. A spec that does
    not compile keeps its own training set (its jobs then fail as ``ours`` would)."""
    from spectrl_dsl.pipeline import compile_file

    plans: dict[str, PaperPlan | None] = {}
    out = []
    for job in jobs:
        if job.spec not in plans:
            try:
                plans[job.spec] = paper_plan(compile_file(job.spec))
            except SpecError:
                plans[job.spec] = None
        plan = plans[job.spec]
        chosen = tuple(int(b) for b in (budgets or (plan.budgets if plan else PAPER_BUDGETS)))
        for b in chosen:
            ov = {k: v for k, v in job.overrides if k not in BUDGET_SETTINGS}
            ov.update({k: b for k in BUDGET_SETTINGS})
            out.append(dataclasses.replace(job, overrides=tuple(sorted(ov.items())),
                                           protocol="paper", budget=b,
                                           train=plan.train if plan else None))
    return out


def _groups(results: Iterable) -> dict[int, list]:
    by_seed: dict[int, list] = {}
    for r in results:
        by_seed.setdefault(r.job.seed, []).append(r)
    return by_seed


def _rank(r):
    """Best first: more unseen successes, then more training successes, then a smaller budget."""
    return (-r.unseen_success, -r.train_success, r.job.budget or 0)


def best_per_seed(results: Iterable) -> list:
    """Per seed (in the order the seeds first appear): the result of its best budget (most
    unseen successes; ties: more training successes, then the smaller budget), or its first
    failed result when every budget failed."""
    out = []
    for rs in _groups(results).values():
        good = [r for r in rs if r.error is None]
        out.append(min(good, key=_rank) if good else rs[0])
    return out


def budget_medians(results: Iterable) -> list[tuple[int, float | None]]:
    """Per budget (increasing): the median unseen count over its seeds that ran, or None."""
    by_budget: dict[int, list[int]] = {}
    for r in results:
        by_budget.setdefault(int(r.job.budget or 0), [])
        if r.error is None:
            by_budget[int(r.job.budget or 0)].append(r.unseen_success)
    return [(b, statistics.median(u) if u else None) for b, u in sorted(by_budget.items())]


def best_budget(results: Sequence) -> tuple[int | None, list]:
    """The paper's reading: the budget whose median unseen count over seeds is highest (ties:
    the smaller budget), and that budget's results (one per seed). ``(None, [])`` when no
    budget has a seed that ran."""
    scored = [(m, b) for b, m in budget_medians(results) if m is not None]
    if not scored:
        return None, []
    best = max(scored, key=lambda mb: (mb[0], -mb[1]))[1]
    return best, [r for r in results if int(r.job.budget or 0) == best]


def describe_jobs(jobs: Sequence) -> str:
    """The plan of ``jobs``, one line per job: its label, overrides, training and unseen sets
    (``spectrl bench --dry-run``). Compiles each spec once; a spec that does not compile says so."""
    from spectrl_dsl.pipeline import compile_file

    irs: dict[tuple[str, tuple | None], object] = {}
    lines = []
    for job in jobs:
        key = (job.spec, job.train)
        if key not in irs:
            try:
                ir = compile_file(job.spec)
                irs[key] = with_training(ir, job.train) if job.train is not None else ir
            except SpecError as err:
                d = err.diagnostics[0] if err.diagnostics else None
                irs[key] = f"does not compile ({d.code}: {d.message})" if d else "does not compile"
        ir = irs[key]
        ov = ", ".join(f"{k}={v}" for k, v in job.overrides) or "-"
        if isinstance(ir, str):
            where = ir
        else:
            skipped = " (without the training instances)" if any(
                i in ir.test for i in ir.train.indices()) else ""
            where = f"train {ir.train} | unseen {ir.test}{skipped}"
        lines.append(f"{job.label} [{job.protocol}]: {where} | overrides: {ov}")
    return "\n".join(lines) + ("\n" if lines else "")


def _n(x) -> str:
    if x is None:
        return "-"
    return f"{x:.1f}" if isinstance(x, float) and not x.is_integer() else str(int(x))


def protocol_cell(summary) -> str:
    """The report's protocol cell of a ``suite.Summary``: ``ours``, or for ``paper`` the best
    budget (the one whose median is the row's), every budget's median unseen count, and each
    seed's own best (count@budget) with their median."""
    if summary.protocol != "paper":
        return summary.protocol
    if summary.best_budget is None:
        return "paper (no budget ran)"
    medians = ", ".join(f"{b}: {_n(m)}" for b, m in summary.budget_medians)
    cell = f"paper, best {summary.best_budget} it. (medians {medians}"
    if summary.seed_best:
        per_seed = ", ".join(f"{u}@{b}" for _, b, u in summary.seed_best)
        cell += f"; each seed's best {per_seed}, median {_n(summary.seed_best_median)}"
    return cell + ")"

