"""Files that appear whole or not at all (checkpoints, replay buffers, manifests)."""

from __future__ import annotations

import os


def write_whole(path: str, write) -> None:
    """``write(path + ".part")``, then rename it to ``path``: the file appears whole or not at all. A failed write
    (a full disk, a read-only folder) removes its ``.part`` and raises."""
    part = path + ".part"
    try:
        write(part)
        os.replace(part, path)
    except BaseException:
        if os.path.exists(part):
            os.remove(part)
        raise
