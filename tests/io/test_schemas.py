"""Every schema in schemas/ is a valid JSON Schema (checked here once, not on every run of a command), and the two
validators of dmpctl.io.schema agree on it."""

from __future__ import annotations

import copy
import json
import random

import jsonschema
import pytest

from dmpctl.io.schema import SCHEMA_DIR

SCHEMAS = sorted(SCHEMA_DIR.glob("*.schema.json"))


def test_there_are_schemas():
    assert len(SCHEMAS) >= 12


@pytest.mark.parametrize("path", SCHEMAS, ids=lambda p: p.name)
def test_schema_is_valid(path):
    schema = json.loads(path.read_text())
    jsonschema.validators.validator_for(schema).check_schema(schema)
    assert schema["$id"].endswith(path.name)


def _paths(doc, prefix=()):
    """Every (path, value) in a JSON document, containers included; of a list, its first and last item."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i in sorted({0, len(doc) - 1}) if doc else ():
            yield from _paths(doc[i], (*prefix, i))


def _shortened(doc, n=4):
    """The document with long lists cut to n items (the same structure, validated 20x faster)."""
    if isinstance(doc, dict):
        return {k: _shortened(v, n) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_shortened(v, n) for v in doc[:n]]
    return doc


def _mutations(value):
    """Wrong kinds of value a hand-edited or foreign file holds at a place."""
    yield "a string"
    yield None
    yield True
    yield -1
    yield 1.5
    yield 1e300
    yield []
    yield {}
    if isinstance(value, list):
        yield value[:-1]
        yield [*value, value[-1] if value else 0]
    if isinstance(value, dict) and value:
        yield {k: v for k, v in list(value.items())[1:]}  # a key missing
        yield {**value, "unexpected_key": 1}
    if isinstance(value, int | float) and not isinstance(value, bool):
        yield -value
        yield float(value) if isinstance(value, int) else int(value)


def _replace(doc, path, value):
    doc = copy.deepcopy(doc)
    if not path:
        return value
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return doc


@pytest.mark.parametrize(("kind", "n_places"), [("model", 90), ("manifest", 200)])
def test_both_validators_agree_on_valid_and_broken_documents(kind, n_places, pipeline):
    """jsonschema-rs (every document) and python-jsonschema (the messages of rejected ones) give the same verdict
    on real documents (the fixtures' joint model, with its task, force and orientation DMPs and its robot; the
    40-hole manifest) and on places of them made wrong in the ways above (about a thousand variants each)."""
    from dmpctl.io.schema import _fast_validator, _validator

    if kind == "model":
        doc = json.loads(pipeline["model"].read_text())
    else:
        doc = json.loads((pipeline["holes"] / "manifest.json").read_text())
    fast, slow = _fast_validator(kind), _validator(kind)
    assert fast.is_valid(doc) and slow.is_valid(doc)
    short = _shortened(doc)
    assert fast.is_valid(short) and slow.is_valid(short)
    places = list(_paths(short))
    checked = rejected = 0
    for path, value in random.Random(8).sample(places, min(len(places), n_places)):
        for bad in _mutations(value):
            variant = _replace(short, path, bad)
            verdict = fast.is_valid(variant)
            assert verdict == slow.is_valid(variant), (path, bad)
            checked, rejected = checked + 1, rejected + (not verdict)
    assert checked > 700 and rejected > checked // 4  # the variants exercise the schema
