"""Aggregate the jobs of several ``spectrl bench`` reports into one report (no artifacts).

    .venv/bin/python benchmarks/paper_protocol/merge.py -o DIR RUN1/results.json RUN2/results.json ...

Each ``spectrl bench --protocol paper --budgets B`` run holds one budget's jobs; a job is a
pure function of its arguments and seed (``spectrl_dsl.suite``), so jobs from several runs
aggregate as if one run had held them all (``suite.aggregate``: per benchmark, the best
budget by the median over seeds, each seed's own best beside). A job found in two reports
is kept once (the first).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from spectrl_dsl.suite import InstanceOutcome, Job, JobResult, aggregate, markdown_table, write_report


def _tuple(v):
    return tuple(v) if isinstance(v, list) else v


def load_results(path) -> list[JobResult]:
    """The jobs of a report's ``results.json`` as ``JobResult``s (without their artifacts)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    out = []
    for d in doc["jobs"]:
        j = d["job"]
        job = Job(j["spec"], j["method"], int(j["seed"]),
                  tuple(sorted((k, _tuple(v)) for k, v in j["overrides"].items())),
                  j["max_unseen"], int(j["threads"]), j.get("protocol", "ours"),
                  None if j.get("train") is None else tuple(j["train"]), j.get("budget"))
        instances = tuple(InstanceOutcome(o["instance"], o["kind"] == "train", o["success"],
                                          o["passed"], tuple(o["path"]), o["error"])
                          for o in d["instances"])
        out.append(JobResult(job, d["train_total"], d["train_success"], d["unseen_success"],
                             d["unseen_tried"], instances, tuple(sorted(d["guards"].items())),
                             tuple((e, tuple(v)) for e, v in d["dropped"].items()),
                             d["artifact_sha256"], d["seconds"], d["train_seconds"], d["error"]))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+", type=Path, help="results.json files")
    parser.add_argument("-o", "--output-dir", type=Path, required=True)
    args = parser.parse_args(argv)
    results, seen, commands = [], set(), []
    for path in args.reports:
        commands.append(json.loads(path.read_text(encoding="utf-8"))["meta"].get("command"))
        for r in load_results(path):
            if r.job not in seen:
                seen.add(r.job)
                results.append(r)
    # benchmark by benchmark (in the order of the first report), budgets in increasing order
    order = {b: k for k, b in enumerate(dict.fromkeys(r.job.benchmark for r in results))}
    results.sort(key=lambda r: (order[r.job.benchmark], r.job.method, r.job.seed, r.job.budget or 0))
    summaries = aggregate(results)
    meta = {"merged_from": [str(p) for p in args.reports], "commands": commands,
            "jobs": len(results)}
    written = write_report(results, summaries, args.output_dir, meta, artifacts=False)
    print(markdown_table(summaries), end="")
    print(f"wrote {written['markdown']} and {written['json']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
