"""Row discovery shared by scripts/run_batch.sh (batch.py) and
scripts/Snakefile: a row is a sub-folder of ROWS_DIR, or a symbolic link to
one (the usual way to gather recordings from several places), that holds a
rig.json. An empty selection is an error for both entry points."""

import os


class NoRowsError(Exception):
    pass


def discover_rows(rows_dir):
    """Sorted names of the rows in rows_dir (links followed). Raises
    NoRowsError naming the folder when it is missing or holds no row."""
    if not os.path.isdir(rows_dir):
        raise NoRowsError("%s: no such folder" % rows_dir)
    rows = sorted(
        n for n in os.listdir(rows_dir)
        if not n.startswith(".")
        and os.path.isfile(os.path.join(rows_dir, n, "rig.json")))
    if not rows:
        raise NoRowsError("%s: no row folders (sub-folders or links to "
                          "folders with a rig.json)" % rows_dir)
    return rows
