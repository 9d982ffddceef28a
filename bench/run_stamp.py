"""What a bench script's result file says of its run: the results folder (made, with its logs/),
the commit measured and whether the work tree had uncommitted changes to tracked files, and when
it started. Shared by tiled_bench.py and tiled_io_bench.py."""
import datetime
import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def start_run():
    """(results folder, short commit, dirty, start time in UTC)."""
    results = os.path.join(ROOT, "bench", "results")
    os.makedirs(os.path.join(results, "logs"), exist_ok=True)
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return results, commit, bool(dirty), datetime.datetime.utcnow()
