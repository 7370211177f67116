"""JSON Schema files for peers written in other languages."""

from __future__ import annotations

import json
from pathlib import Path

from schemas.codec import schema_name
from schemas.messages import ALL_TYPES

JSON_DIR = Path(__file__).parent / "json"


def rendered() -> dict[str, str]:
    """File name -> text, exactly as `export` writes it."""
    out = {}
    for cls in ALL_TYPES:
        schema = cls.model_json_schema()
        schema["$id"] = schema_name(cls)
        schema["x-holostep-version"] = cls.VERSION
        out[f"{cls.TYPE}.json"] = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    return out


def export(directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in rendered().items():
        path = directory / name
        path.write_text(text)
        written.append(path)
    return written
