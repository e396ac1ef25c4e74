"""Set one key in a config file in place, keeping every other line and comment
(`pioneer-bridge calibrate --save`). Python's tomllib only reads, so this edits lines: the
key's own line in its ``[section]`` is replaced, or the key is added under the section's
header, or the section is appended. The result must still load (``load_config``: the
value in range, the file valid TOML), else nothing is written; the file is replaced
atomically."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from .config import ConfigError, load_config

_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.-]+)\s*\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")


def with_key(text: str, section: str, key: str, literal: str) -> str:
    """``text`` with ``key = literal`` in ``[section]`` (see the module docstring)."""
    lines = text.splitlines(keepends=True)
    assign = re.compile(rf"^\s*{re.escape(key)}\s*=")
    start = next(
        (i for i, ln in enumerate(lines) if (m := _HEADER.match(ln)) and m.group(1) == section),
        None,
    )
    new = f"{key} = {literal}\n"
    if start is None:
        if lines and not lines[-1].endswith("\n"):
            lines[-1] += "\n"
        sep = "\n" if lines else ""
        return "".join(lines) + f"{sep}[{section}]\n{new}"
    end = next((i for i in range(start + 1, len(lines)) if _ANY_HEADER.match(lines[i])), None)
    end = len(lines) if end is None else end
    for i in range(start + 1, end):
        if assign.match(lines[i]):
            lines[i] = new
            return "".join(lines)
    lines.insert(start + 1, new)
    return "".join(lines)


def save_value(path: str | Path, section: str, key: str, literal: str) -> None:
    """Write ``key = literal`` (a TOML value) into ``[section]`` of the config file ``path``;
    ConfigError (file untouched) if it cannot be read or the result does not load."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError(f"cannot read {p}: {e.strerror}") from None
    new = with_key(text, section, key, literal)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(new)
        os.chmod(tmp, p.stat().st_mode & 0o7777)
        try:
            load_config(tmp, environ={})
        except ConfigError as e:
            raise ConfigError(
                f"{p}: the edited file would not load ({e}); add `{key} = {literal}` under "
                f"[{section}] yourself"
            ) from None
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
