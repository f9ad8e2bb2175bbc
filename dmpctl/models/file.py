"""The model JSON (schemas/model.schema.json): every number needed to regenerate a trajectory bit for bit.

The one reader and writer of ``model.json``: :func:`load_model` validates the file and returns the typed model
of its space (:mod:`dmpctl.models`); :func:`write_model` is its inverse. Floats are written with ``repr``
precision (Python's JSON does), so a model read back rebuilds the same float64 values and therefore the same
trajectories.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dmpctl.errors import DataError
from dmpctl.io.atomic import atomic_write_text
from dmpctl.io.schema import read_json, validate_document

if TYPE_CHECKING:
    from dmpctl.models.base import Model

MODEL_FORMAT = "dmpctl.model"
#: 2: per-DOF settling tolerances in the DOF's own units (version 1 models ended within 1e-5 of any unit);
#: 3: orientation and SPD DMPs as the discrete DMP of their logarithm at the goal ("chart").
MODEL_VERSION = 3


def model_document(model: Model) -> dict[str, Any]:
    """The JSON document of a model: the common header, the space's own part, settings and provenance."""
    doc: dict[str, Any] = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "space": model.space}
    if model.needs_robot:  # a peg belongs to demonstrations of the cell, not to a raw or SPD profile
        doc["peg"] = model.peg
    doc.update(model.body())
    doc["settings"] = model.settings.to_dict()
    if model.provenance is not None:
        doc["provenance"] = model.provenance.to_dict()
    return doc


def write_model(path: str | Path, model: Model) -> None:
    """Write ``model`` atomically after checking it against the schema (a bug guard: we never write a bad one)."""
    doc = model_document(model)
    validate_document(doc, "model", path)
    atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def load_model(path: str | Path) -> Model:
    """Read and validate a model file into its space's typed model.

    A truncated or malformed file, an unknown format or version, missing fields or arrays of the wrong shape
    are a DataError naming the file.
    """
    from dmpctl.models.base import model_class

    path = Path(path)
    try:
        head = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        head = None  # read_json reports it properly
    if isinstance(head, dict) and head.get("format") == MODEL_FORMAT and head.get("version") != MODEL_VERSION:
        raise DataError(
            path,
            f"model version {head.get('version')!r} is not supported (this dmpctl reads version {MODEL_VERSION}); "
            "fit it again",
        )
    if isinstance(head, dict) and "format" in head and head["format"] != MODEL_FORMAT:
        raise DataError(path, f"not a dmpctl model (format {head['format']!r})")
    doc = read_json(path, "model") if head is None else _validated(head, path)
    try:
        model = model_class(doc["space"]).from_doc(doc, path)
        return dataclasses.replace(model, peg=doc["peg"]) if "peg" in doc else model
    except (KeyError, TypeError, ValueError) as exc:  # shapes and values the schema cannot express
        raise DataError(path, f"inconsistent model: {exc}") from None


def _validated(doc: Any, path: Path) -> dict[str, Any]:
    validate_document(doc, "model", path)
    return doc
