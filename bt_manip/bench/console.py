"""What long commands (``bench ...``, ``grasp-db build``) show and write: tqdm progress bars on
standard error with an ETA, shown only when standard error is a terminal (quiet in logs, pipes and
CI), and the JSON figures files."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import IO, Any

from tqdm import tqdm

from bt_manip.errors import BtManipError


def is_terminal(stream: IO[str] | None = None) -> bool:
    """Whether ``stream`` (default: standard error) is a terminal."""
    s = stream if stream is not None else sys.stderr
    return bool(getattr(s, "isatty", lambda: False)())


def progress_bar(total: int, desc: str, unit: str = "it", stream: IO[str] | None = None) -> tqdm[Any]:
    """A bar over ``total`` steps (elapsed, ETA, rate), disabled when ``stream`` is not a terminal."""
    s = stream if stream is not None else sys.stderr
    return tqdm(total=total, desc=desc, unit=unit, file=s, disable=not is_terminal(s), dynamic_ncols=True,
                smoothing=0.1)


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` (its directory created); returns the path.

    Raises:
        BtManipError: the file cannot be written (what the system said).
    """
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise BtManipError(f"--json {out}: cannot write it ({exc.strerror or exc})") from None
    return out
