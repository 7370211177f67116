"""JSON Schema files for peers written in other languages."""

from __future__ import annotations

import argparse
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


def cmd_export(args: argparse.Namespace) -> int:
    for path in export(Path(args.dir)):
        print(path)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """`holostep schemas export DIR`, an entry point of `holostep.commands`."""
    schemas = sub.add_parser("schemas", help="message schemas")
    ssub = schemas.add_subparsers(dest="schemas_command", required=True, metavar="ACTION")
    exp = ssub.add_parser("export", help="write one JSON Schema file per message type")
    exp.add_argument("dir")
    exp.set_defaults(func=cmd_export)
