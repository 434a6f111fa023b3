"""The scenario keys as the Markdown table of docs/scenarios.md, generated from the key docs,
units and ranges of `warpdem.stirring.config` (a test checks that the docs hold this text):

    python -c "from warpdem.stirring.keys_doc import schema_markdown; print(schema_markdown())"
"""

from __future__ import annotations

import json

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from warpdem.stirring.config import _TYPE_NAMES, ScenarioModel, _range


def _rows(model: type[BaseModel], prefix: str):
    for k, f in model.model_fields.items():
        if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
            yield from _rows(f.annotation, prefix + k + ".")
        else:
            yield prefix + k, f


def _type_name(f: FieldInfo) -> str:
    ann = f.annotation
    args = getattr(ann, "__args__", None)
    nullable = args is not None and type(None) in args
    base = next((a for a in args if a is not type(None)), ann) if nullable else ann
    base = getattr(base, "__origin__", base)  # Annotated[float, ...] -> float
    name = _TYPE_NAMES.get(base, str(base))
    return name + (" or null" if nullable else "")


def schema_markdown() -> str:
    """The scenario keys as a Markdown table (the table in docs/scenarios.md is this text)."""
    lines = ["| key | type | default | allowed | unit | meaning |", "|---|---|---|---|---|---|"]
    for path, f in _rows(ScenarioModel, ""):
        extra = f.json_schema_extra or {}
        if f.is_required():
            default = "required"
        else:
            default = extra.get("default_shown") or json.dumps(f.default)
        allowed = _range(extra) if extra.get("lo") is not None else ""
        lines.append(f"| `{path}` | {_type_name(f)} | {default} | {allowed} | {extra.get('unit', '-')} | {f.description or ''} |")
    return "\n".join(lines)
