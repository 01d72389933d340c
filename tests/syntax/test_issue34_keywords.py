"""A misspelt keyword gets "did you mean" (issue 34: ``spec acheive goal`` said only
"unexpected name 'goal'")."""

import pytest

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.syntax.parser import parse

HEAD = "env car2d\npred goal = reach((4, 8), 1)\n"


def _help(source: str) -> str:
    with pytest.raises(SpecError) as caught:
        parse(source, "t.spec")
    return caught.value.diagnostics[0].help or ""


@pytest.mark.parametrize("source, keyword", [
    (HEAD + "task t {\n    spec acheive goal\n}\n", "achieve"),
    (HEAD + "taks t {\n    spec achieve goal\n}\n", "task"),
    (HEAD + "task t {\n    spec achieve goal ensurng goal\n}\n", "ensuring"),
    (HEAD + "task t {\n    spec alwys goal\n}\n", "always"),
])
def test_a_misspelt_keyword_is_named(source, keyword):
    assert f"did you mean '{keyword}'?" in _help(source)


def test_a_name_far_from_every_keyword_gets_no_guess():
    assert "did you mean" not in _help(HEAD + "task t {\n    spec zzzzqq goal\n}\n")
