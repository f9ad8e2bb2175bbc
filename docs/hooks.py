"""mkdocs hooks: the pages that are generated from the code, so they cannot drift from it.

* ``reference/api/<module>.md``: one page per module listed under "Python API" in ``mkdocs.yml``'s nav, each
  a mkdocstrings directive for ``dmpctl.<module>``. The nav is the one list: a module renamed or moved is a
  one-line change there (``reference/api/io.model.md`` became ``reference/api/models.file.md``).
* ``reference/formats.md``: the line ``<!-- schemas -->`` is replaced by one section per ``schemas/*.json``
  (title, description, the table rules of its ``x-dmpctl`` block and its fields), so the page says what the
  validators check.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
SCHEMAS = ROOT / "schemas"
API_DIR = "reference/api/"
SCHEMAS_MARKER = "<!-- schemas -->"


def _nav_paths(nav: Any) -> list[str]:
    """Every page path in a nav (mkdocs.yml's nested lists of ``{title: path}``)."""
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, list):
        return [p for item in nav for p in _nav_paths(item)]
    if isinstance(nav, dict):
        return [p for value in nav.values() for p in _nav_paths(value)]
    return []


def on_files(files: Files, config: Any) -> Files:
    for path in _nav_paths(config["nav"]):
        if path.startswith(API_DIR) and files.get_file_from_path(path) is None:
            module = "dmpctl." + path.removeprefix(API_DIR).removesuffix(".md")
            content = f"# `{module}`\n\n::: {module}\n"
            files.append(File.generated(config, path, content=content))
    return files


def _type(spec: dict[str, Any]) -> str:
    if "const" in spec:
        return f"`{json.dumps(spec['const'])}`"
    if "enum" in spec:
        return " \\| ".join(f"`{json.dumps(v)}`" for v in spec["enum"])
    kind = spec.get("type", "")
    if isinstance(kind, list):
        kind = " \\| ".join(kind)
    if kind == "array" and isinstance(spec.get("items"), dict) and spec["items"].get("type"):
        kind = f"array of {spec['items']['type']}"
    return kind or "any"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _fields(props: dict[str, Any], required: set[str], prefix: str = "", depth: int = 0) -> list[str]:
    rows = []
    for name, spec in props.items():
        spec = spec if isinstance(spec, dict) else {}
        full = f"{prefix}{name}"
        req = "yes" if name in required else ""
        rows.append(f"| `{full}` | {_type(spec)} | {req} | {_cell(spec.get('description', ''))} |")
        if depth < 1 and isinstance(spec.get("properties"), dict):
            rows += _fields(spec["properties"], set(spec.get("required", [])), f"{full}.", depth + 1)
    return rows


def _rules(x: dict[str, Any]) -> list[str]:
    """The table-level rules of a schema's ``x-dmpctl`` block, one bullet each."""
    out = []
    for key, value in x.items():
        if key == "format":
            continue
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            value = ", ".join(f"`{v}`" for v in value)
        elif isinstance(value, dict | list):
            value = f"`{json.dumps(value)}`"
        else:
            value = f"`{json.dumps(value)}`"
        out.append(f"* `{key}`: {value}")
    return out


def schema_section(path: Path) -> str:
    schema = json.loads(path.read_text())
    name = path.name.removesuffix(".schema.json")
    x = schema.get("x-dmpctl", {})
    lines = [f"### `{name}`: {schema.get('title', name)} {{#{name}}}", "", _cell(schema.get("description", "")), ""]
    lines.append(f"Format: {x.get('format', 'json')}; schema: `schemas/{path.name}`.")
    lines.append("")
    rules = _rules(x)
    if rules:
        lines += ["Table rules (`x-dmpctl`):", "", *rules, ""]
    props = schema.get("properties", {})
    if props:
        lines += ["| field | type | required | meaning |", "|---|---|---|---|"]
        lines += _fields(props, set(schema.get("required", [])))
        lines.append("")
    return "\n".join(lines)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    if SCHEMAS_MARKER not in markdown:
        return markdown
    sections = "\n".join(schema_section(p) for p in sorted(SCHEMAS.glob("*.schema.json")))
    return markdown.replace(SCHEMAS_MARKER, sections)
