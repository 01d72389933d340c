"""JSON round trip, versioning, and the text dump."""

from __future__ import annotations

import json

import pytest

from spectrl_dsl.ir.serialize import IRFormatError, dump_json, dump_text, load_json

from .helpers import compile_text
from .test_instances import RULES, TOWER


@pytest.mark.parametrize("text", [TOWER, RULES], ids=["tower", "rules"])
def test_round_trip_is_equal_and_deterministic(text):
    ir = compile_text(text, "x.spec")
    dumped = dump_json(ir)
    back = load_json(dumped)
    assert back == ir
    assert dump_json(back) == dumped
    assert dump_json(compile_text(text, "x.spec")) == dumped
    # spans and the source survive, so errors still point into the .spec
    assert back.source == ir.source and back.filename == "x.spec"
    assert [c.span for c in back.checks] == [c.span for c in ir.checks]
    assert [r.span for c in back.checks for r in c.rules] == \
        [r.span for c in ir.checks for r in c.rules]


def test_header_and_version():
    data = json.loads(dump_json(compile_text(TOWER)))
    assert data["format"] == "spectrl-ir" and data["version"] == 1
    data["version"] = 99
    with pytest.raises(IRFormatError, match="version 99"):
        load_json(json.dumps(data))
    with pytest.raises(IRFormatError):
        load_json('{"format": "something else"}')
    with pytest.raises(IRFormatError):
        load_json("not json")
    del data["edges"]
    data["version"] = 1
    with pytest.raises(IRFormatError, match="malformed"):
        load_json(json.dumps(data))


def test_text_dump_lists_graph_and_closed_forms():
    text = dump_text(compile_text(TOWER))
    assert "v1 -> v2\n    target source[7 - i]\n    safety true" in text
    assert "source[7 - i] = inside(box((12, 14 - 2*i), (14, 16 - 2*i)))" in text
    assert "init = normal((13, 17 - 2*i), 0.3, trunc = 1)" in text
    assert "finals v2" in text and "train 0..3" in text and "test 4..7" in text
