"""One exception type for every bad input, so callers (and the CLI) can report it in one line."""

from __future__ import annotations


class InputError(ValueError):
    """A bad vehicle, track or argument; the message names the file, row and field.

    The CLI prints ``str(error)`` on one line and exits non-zero, with no traceback.
    """


def format_pydantic_error(exc: Exception, source: str, row: str | None = None) -> str:
    """Turn a pydantic ``ValidationError`` into one line: ``source[, row]: field: message``."""
    errors = getattr(exc, "errors", None)
    where = f"{source}, {row}" if row else source
    if errors is None:
        return f"{where}: {exc}"
    parts = []
    for err in errors():
        field = ".".join(str(p) for p in err.get("loc", ())) or "(value)"
        msg = err.get("msg", "invalid")
        if err.get("type") == "extra_forbidden":
            msg = "unknown key"
        parts.append(f"field '{field}': {msg}")
    return f"{where}: " + "; ".join(parts)
