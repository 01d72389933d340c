"""An open test range stops after max_open_instances instances even if every one passes."""

from types import SimpleNamespace

from spectrl_dsl.generator.generator import evaluate_instances


class _AlwaysPasses:
    def __init__(self, **settings):
        self.settings = {"max_failures": 5, **settings}
        self.calls = []

    def evaluate(self, i, rollouts=None, seed=None):
        self.calls.append(i)
        return SimpleNamespace(index=i, passed=True, error=None)


def test_open_range_is_capped():
    gen = _AlwaysPasses(max_open_instances=7)
    results = list(evaluate_instances(gen, ((0, 2), (3, None))))
    assert [r.index for r in results] == list(range(0, 10))  # 3 closed + 7 open


def test_artifacts_without_the_setting_use_the_default_cap():
    gen = _AlwaysPasses()
    results = list(evaluate_instances(gen, ((5, None),)))
    assert len(results) == 200 and results[-1].index == 204


def test_open_range_still_stops_at_consecutive_failures():
    gen = _AlwaysPasses(max_open_instances=50)
    gen.evaluate = lambda i, r=None, s=None: SimpleNamespace(index=i, passed=i < 4, error=None)
    assert [r.index for r in evaluate_instances(gen, ((0, None),))] == list(range(0, 9))
