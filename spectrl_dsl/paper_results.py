"""The GenRL paper's reported numbers, as data, keyed by the stem of the example file.

Counts are *successful* instances (success probability from 1000 rollouts >
0.9): on the training set T and on the unseen instances (tried in increasing
index until five consecutive failures). ``train is None`` means the paper's
"All". Every entry names its table or figure in the paper (section 6 and the
appendix); the figure and table numbers are those of the compiled paper, as
the headers of ``examples/*.spec`` cite them.

Where the paper gives several settings for one benchmark, each is an entry:
the appendix tables use |T| = 6 and report the count after 200..1000
iterations (we keep the best, the number the paper puts in bold); Table 1
compares the baselines at |T| = 5 or 10. :func:`paper_result` picks the entry
whose |T| matches the run's, else the method's first entry.

The paper says it reports the median of five runs (section 6, "Setup").
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PaperResult", "PAPER_RESULTS", "NREACH_UNSEEN", "NREACH_OBS_UNSEEN",
           "paper_result", "paper_methods"]


@dataclass(frozen=True)
class PaperResult:
    method: str            # genrl | base1 | base2 | base3 | psmp
    train: int | None      # successful training instances; None = "All"
    train_size: int        # |T|
    unseen: int            # successful unseen instances
    source: str            # where the paper reports it
    note: str = ""

    @property
    def train_text(self) -> str:
        return "All" if self.train is None else str(self.train)

    @property
    def train_count(self) -> int:
        return self.train_size if self.train is None else self.train

    def to_dict(self) -> dict:
        return {"method": self.method, "train": self.train_text, "train_size": self.train_size,
                "unseen": self.unseen, "source": self.source, "note": self.note}


R = PaperResult

#: NReach(n) and NReachObs(n), n = 1..5: best unseen (appendix Tables 4 and 5, |T| = 6).
NREACH_UNSEEN = (13, 13, 9, 6, 5)
NREACH_OBS_UNSEEN = (8, 8, 6, 5, 5)

_T3 = "appendix Table 3 (1-reachability), best over 200-1000 iterations"
_T1 = "Table 1"
_ARM = "Figs. 13-14 (tower destacking: 8 blocks, train on the top 4)"
_T7 = "appendix Table 7 (classic control), best over 100-500 iterations; Fig. 15"


def _table1(psmp, base1, base2, base3, genrl, size: int, row: str) -> tuple[PaperResult, ...]:
    """A row of Table 1: (train, unseen) per tool; train None = All."""
    src = f"{_T1}, {row}, |T| = {size}"
    return tuple(R(m, t, size, u, src) for m, (t, u) in
                 (("psmp", psmp), ("base1", base1), ("base2", base2), ("base3", base3),
                  ("genrl", genrl)))


PAPER_RESULTS: dict[str, tuple[PaperResult, ...]] = {
    # 1-reachability (Car2D)
    "reach_init": (R("genrl", None, 6, 116, _T3, "109 after 1000 iterations"),)
    + _table1((1, 3), (0, 0), (8, 3), (8, 1), (None, 10), 10, "Fig. 5 (moving initial distribution)"),
    "reach_init_obs": (R("genrl", None, 6, 59, _T3, "22 after 200 iterations"),)
    + _table1((1, 1), (0, 0), (6, 1), (9, 0), (None, 10), 10,
              "Fig. 6 (moving initial distribution, obstacle)"),
    "reach_both": (R("genrl", None, 6, 13, _T3),)
    + _table1((None, 8), (0, 0), (None, 2), (None, 1), (None, 4), 5,
              "Fig. 4 (moving initial and goal distributions)"),
    "reach_goal": (R("genrl", None, 6, 21, _T3, "10 after 1000 iterations"),),
    "reach_goal_obs": (R("genrl", None, 6, 15, _T3),),
    "reach_both_obs": (R("genrl", None, 6, 8, _T3, "8 after every iteration count"),),
    # N-reachability (the examples use n = 3)
    "nreach": (R("genrl", None, 6, NREACH_UNSEEN[2], "appendix Table 4, NReach(3)",
                 "NReach(1..5): 13, 13, 9, 6, 5"),),
    "nreach_obs": (R("genrl", None, 6, NREACH_OBS_UNSEEN[2], "appendix Table 5, NReachObs(3)",
                     "NReachObs(1..5): 8, 8, 6, 5, 5"),),
    # Choice
    "choice": (R("genrl", None, 6, 7, "Table 2, Fig. 2", "guard (i <= 4); appendix Table 6: (i <= 5)"),),
    "choice_goal": (R("genrl", None, 6, 5, "Table 2, Fig. 7", "guard (i <= 4); appendix Table 6: (i <= 5)"),),
    "choice2": (R("genrl", None, 6, 5, "Table 2, Fig. 8", "guards (i <= 4), (i <= 4)"),),
    # Tower destacking (two-link arm): all 4 training and all 4 unseen blocks
    "tower": (R("genrl", None, 4, 4, _ARM + "; Fig. 1, Fig. 11"),),
    "tower_opposite": (R("genrl", None, 4, 4, _ARM),),
    "tower_horizontal": (R("genrl", None, 4, 4, _ARM + "; Fig. 12"),),
    "pick_drop_same": (R("genrl", None, 4, 4, _ARM + "; Fig. 9"),),
    "pick_drop_opposite": (R("genrl", None, 4, 4, _ARM + "; Fig. 10"),),
    # Classic control (induction on an environment parameter)
    "cartpole": (R("genrl", None, 5, 14, _T7, "after 400 iterations"),),
    "pendulum": (R("genrl", None, 5, 12, _T7, "after 500 iterations"),),
    "acrobot": (R("genrl", None, 5, 10, _T7, "after 500 iterations"),),
}


def paper_result(stem: str, method: str, train_size: int | None = None) -> PaperResult | None:
    """The paper's number for a benchmark and method: the entry with ``|T| == train_size``
    when there is one, else the method's first entry; None when the paper has none."""
    entries = [r for r in PAPER_RESULTS.get(stem, ()) if r.method == method]
    if not entries:
        return None
    if train_size is not None:
        for r in entries:
            if r.train_size == train_size:
                return r
    return entries[0]


def paper_methods(stem: str) -> tuple[str, ...]:
    """The methods the paper reports for a benchmark, in the paper's column order."""
    order = ("psmp", "base1", "base2", "base3", "genrl")
    have = {r.method for r in PAPER_RESULTS.get(stem, ())}
    return tuple(m for m in order if m in have)
