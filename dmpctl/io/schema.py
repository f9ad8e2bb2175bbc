"""Load the JSON Schemas in ``schemas/`` and validate JSON documents against them.

The schemas are the contract between stages; the CSV readers in :mod:`dmpctl.io.tables` apply the table-level
rules of each schema's ``x-dmpctl`` block (column order, minimum rows, strictly increasing time, radians).

Two validators of the same schemas. Every document is checked by jsonschema-rs (compiled Rust: ~10 µs for a
model.json, 0.02-0.04 s to import); only a document it rejects is run through python-jsonschema, whose error
(the first by path) is the one-line message a user sees. Why: python-jsonschema costs 0.04 s to import on an
idle 2-core machine and 0.1-0.25 s on a busy one, plus 15 ms to validate a model, of a ``generate`` that
should take 0.5 s; its messages are the ones the tests and users know. The two agree on every schema here
(tests/io/test_schemas.py mutates valid documents of each kind and checks both verdicts).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import jsonschema_rs

from dmpctl.errors import DataError

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"


@functools.cache
def load_schema(name: str) -> dict[str, Any]:
    """The schema ``schemas/<name>.schema.json``."""
    path = SCHEMA_DIR / f"{name}.schema.json"
    with path.open(encoding="utf-8") as fh:
        return json.load(fh)


@functools.cache
def _fast_validator(name: str) -> Any:
    # The schemas themselves are checked against their metaschema in tests/io/test_schemas.py, not on every
    # run. "format" is an annotation (draft 2020-12), as for python-jsonschema without a format checker.
    return jsonschema_rs.validator_for(load_schema(name), validate_formats=False)


@functools.cache
def _validator(name: str) -> Any:
    """python-jsonschema's validator (imported only for a document that fails): the error messages."""
    import jsonschema

    schema = load_schema(name)
    return jsonschema.validators.validator_for(schema)(schema)


def is_valid(doc: Any, name: str) -> bool:
    """Whether ``doc`` satisfies schema ``name`` (jsonschema-rs)."""
    return _fast_validator(name).is_valid(doc)


def validate_document(doc: Any, name: str, path: str | Path) -> None:
    """Raise DataError naming the file and the first offending field if ``doc`` breaks schema ``name``."""
    if is_valid(doc, name):
        return
    errors = sorted(_validator(name).iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        err = errors[0]
        where, message = "/".join(str(p) for p in err.absolute_path), err.message
    else:  # the validators disagree (a bug to report): the document is still refused, in jsonschema-rs's words
        err = next(iter(_fast_validator(name).iter_errors(doc)))
        where, message = "/".join(str(p) for p in err.instance_path), err.message
    raise DataError(path, f"{where or '(top level)'}: {message}")


def read_json(path: str | Path, name: str) -> dict[str, Any]:
    """Read and validate a JSON file; a truncated or malformed file is a DataError, not a traceback."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(path, "file not found") from None
    except OSError as exc:
        raise DataError(path, f"cannot read: {exc.strerror}") from None
    if not text.strip():
        raise DataError(path, "file is empty")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        hint = " (truncated?)" if exc.pos >= len(text.rstrip()) - 1 else ""
        raise DataError(path, f"not valid JSON{hint}: {exc.msg}", row=exc.lineno) from None
    validate_document(doc, name, path)
    return doc
