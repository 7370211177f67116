"""One log format for every process: `key=value` fields a person and grep can both read; and the
summary a run ends with, printed the same whichever way it ran."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from pathlib import Path


class KeyValueFormatter(logging.Formatter):
    def __init__(self, node_id: str) -> None:
        super().__init__()
        self.node_id = node_id

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage().replace('"', "'")
        line = f'level={record.levelname.lower()} node={self.node_id} logger={record.name} msg="{text}"'
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


def print_summary(run_dir: Path, echo: Callable[[str], None] = print) -> None:
    """The run's summary.txt (its recorder wrote it), if the run got that far."""
    summary = run_dir / "summary.txt"
    if summary.is_file():
        echo(summary.read_text().rstrip())


def setup(node_id: str, level: int = logging.INFO) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(KeyValueFormatter(node_id))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
