"""pybullet prints its build banner on the C-level stdout when first imported, where a command's
`--json` output would carry it; importing it inside `banner_to_stderr` sends the banner to stderr."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def banner_to_stderr() -> Iterator[None]:
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # the banner sits in C's stdout buffer until flushed
        os.dup2(saved, 1)
        os.close(saved)
