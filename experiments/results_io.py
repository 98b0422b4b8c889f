"""Writing an experiment's results: atomically (a reader never sees a half-written file, an interrupted run
leaves the previous results in place)."""

import json
import os
import tempfile


def write_json_atomic(path, data, indent=1):
    """Write `data` as JSON (`indent` spaces) to `path` (a `pathlib.Path`) through a temporary file in the same
    directory."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=indent)
        os.chmod(tmp, 0o644)  # mkstemp makes it private
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
