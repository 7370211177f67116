"""One log format for every process: `key=value` fields a person and grep can both read."""

from __future__ import annotations

import logging
import sys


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


def setup(node_id: str, level: int = logging.INFO) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(KeyValueFormatter(node_id))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
