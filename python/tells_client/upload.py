"""A sweep file as a Submit request: its text and the map files its documents name."""

import os
import uuid

from tells.v1 import tells_pb2

_BUILTIN_GAMES = {"nav5x5", "keydoor"}


def _games(text):
    """The `game:` of each YAML document (top-level keys only)."""
    games = []
    for line in text.splitlines():
        if line.startswith("game:"):
            value = line[5:].split("#", 1)[0].strip().strip("'\"")
            if value:
                games.append(value)
    return games


def submit_request(path, priority=0):
    with open(path, "rb") as f:
        raw = f.read()
    request = tells_pb2.SubmitRequest(sweep_yaml=raw, source=os.path.basename(path), priority=priority,
                                      request_id=uuid.uuid4().hex)
    folder = os.path.dirname(os.path.abspath(path))
    for game in _games(raw.decode("utf-8", "replace")):
        if game in _BUILTIN_GAMES or game in request.files:
            continue
        # The coordinator checks the map; a path outside the sweep's folder is refused there.
        with open(os.path.join(folder, game), "rb") as f:
            request.files[game] = f.read()
    return request
