"""JSON resources (worlds, vehicles): a shipped file by name, or any file by path, one way.

``load_json(name_or_path, folder, kind, error)`` returns the decoded document and the source
label its parser should name in errors; a bare name ("f450") is looked up in
``common/<folder>/<name>.json``; an unreadable file, bad JSON or an unknown name raises
``error`` naming the file (and, for a name, the shipped ones). ``check_object`` refuses a
document that is not an object or has a key its format does not know.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path


def shipped(folder: str) -> list[str]:
    """Names of the JSON files shipped in ``common/<folder>``."""
    return sorted(
        p.name[:-5] for p in (resources.files("common") / folder).iterdir()
        if p.name.endswith(".json")
    )


def check_object(data, allowed: set[str], source: str, error: type[Exception]) -> None:
    """A decoded document must be an object whose keys are all ``allowed`` (a typo is named)."""
    if not isinstance(data, dict):
        raise error(f"{source}: the top level must be a JSON object")
    unknown = set(data) - allowed
    if unknown:
        raise error(f"{source}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")


def load_json(name_or_path: str | Path, folder: str, kind: str,
              error: type[Exception]) -> tuple[object, str]:
    """(decoded JSON, source label) of a shipped ``kind`` file by name or of a file by path."""
    path = Path(name_or_path)
    if not path.exists() and path.suffix == "" and path.parent == Path("."):
        resource = resources.files("common") / folder / f"{path.name}.json"
        if not resource.is_file():
            raise error(f"no {kind} file {str(path)!r} and no shipped {kind} of that name; "
                        f"shipped: {shipped(folder)}")
        text, source = resource.read_text(), f"{path.name}.json"
    else:
        try:
            text, source = path.read_text(), str(path)
        except OSError as exc:
            raise error(f"cannot read {kind} file {str(path)!r}: {exc.strerror}") from None
        except UnicodeDecodeError as exc:  # JSON is UTF-8: anything else is not a {kind} file
            raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        return json.loads(text), source
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON (line {exc.lineno}, column {exc.colno}: "
                    f"{exc.msg})") from None
