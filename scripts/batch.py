#!/usr/bin/python3
"""Every row of a folder through scripts/run_row.sh, N rows at a time.

    scripts/run_batch.sh ROWS_DIR OUT_DIR [-j N]

A row is a sub-folder of ROWS_DIR with a rig.json. Each row runs in
OUT_DIR/<row>/ (a run_row.sh workspace: resumable, so a second call only
re-runs what changed or failed); its console output goes to
OUT_DIR/<row>/run_row.log. A failed row is reported and the others finish.
Writes, atomically:
  OUT_DIR/measurements.csv  every row's measurements.csv with a first
                            column `row` (rows that failed contribute nothing)
  OUT_DIR/batch.csv         row,status,seconds,log  (status ok / failed)
Exit status: 0 when every row succeeded, 1 when any failed, 2 on bad usage.
With -j N each row's COLMAP/Ceres get max(1, cores / N) threads unless the
row's config.json sets num_threads.
"""

import argparse
import concurrent.futures
import csv
import io
import json
import os
import subprocess
import sys
import time

from rows import NoRowsError, discover_rows

HERE = os.path.dirname(os.path.abspath(__file__))


def write_atomically(path, text):
    tmp = "%s.tmp.%d" % (path, os.getpid())
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def run_one(row_dir, ws, threads):
    os.makedirs(ws, exist_ok=True)
    cfg_path = os.path.join(ws, "config.json")
    if not os.path.exists(cfg_path):
        # The defaults, with this batch's share of the cores.
        subprocess.run(["/usr/bin/python3", os.path.join(HERE, "pipeline.py"),
                        row_dir, ws, "--list"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        try:
            with open(cfg_path) as f:
                cfg = json.load(f)
            if cfg.get("num_threads", 0) == 0:
                cfg["num_threads"] = threads
                write_atomically(cfg_path, json.dumps(cfg, indent=2) + "\n")
        except (OSError, ValueError):
            pass  # run_row.sh reports a broken row/config itself
    log = os.path.join(ws, "run_row.log")
    t0 = time.time()
    with open(log, "w") as f:
        rc = subprocess.run([os.path.join(HERE, "run_row.sh"), row_dir, ws],
                            stdout=f, stderr=subprocess.STDOUT).returncode
    return rc, time.time() - t0, log


def last_error(log):
    try:
        with open(log, errors="replace") as f:
            lines = [l.strip() for l in f if l.strip()]
    except OSError:
        return ""
    # run_row.sh prints "error: stage S failed ..." and, indented below it,
    # "the stage said: error: <file>: <problem>": show both.
    errs = [l for l in lines if l.startswith("error:")]
    said = [l for l in lines if l.startswith("the stage said:")]
    if errs and said:
        return errs[-1] + "; " + said[-1]
    return (errs[-1] if errs else (lines[-1] if lines else ""))


def main():
    ap = argparse.ArgumentParser(prog="run_batch.sh",
                                 description="run_row.sh on every row")
    ap.add_argument("rows_dir")
    ap.add_argument("out_dir")
    ap.add_argument("-j", "--jobs", type=int, default=1,
                    help="rows processed at the same time")
    a = ap.parse_args()
    if a.jobs < 1:
        print("error: -j must be >= 1", file=sys.stderr)
        return 2
    try:
        rows = discover_rows(a.rows_dir)
    except NoRowsError as e:
        print("error: %s" % e, file=sys.stderr)
        return 2
    out = os.path.abspath(a.out_dir)
    os.makedirs(out, exist_ok=True)
    threads = max(1, (os.cpu_count() or 1) // a.jobs)
    print("run_batch: %d rows, %d at a time, %d threads each" %
          (len(rows), a.jobs, threads), flush=True)
    results = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        futures = {ex.submit(run_one,
                             os.path.abspath(os.path.join(a.rows_dir, r)),
                             os.path.join(out, r), threads): r for r in rows}
        for fut in concurrent.futures.as_completed(futures):
            r = futures[fut]
            rc, dt, log = fut.result()
            results[r] = (rc, dt, log)
            if rc == 0:
                print("run_batch: %s ok (%.0f s)" % (r, dt), flush=True)
            else:
                print("run_batch: %s FAILED (%.0f s): %s (log %s)" %
                      (r, dt, last_error(log), log), flush=True)
    # Combined measurements with a `row` column.
    header = None
    lines = []
    for r in rows:
        m = os.path.join(out, r, "measurements.csv")
        if results[r][0] != 0 or not os.path.exists(m):
            continue
        with open(m, newline="") as f:
            table = list(csv.reader(f))
        if not table:
            continue
        if header is None:
            header = ["row"] + table[0]
        elif ["row"] + table[0] != header:
            print("run_batch: %s: measurements.csv columns differ; "
                  "row left out of the combined file" % r, file=sys.stderr)
            continue
        lines += [[r] + t for t in table[1:]]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(header)
        w.writerows(lines)
    write_atomically(os.path.join(out, "measurements.csv"), buf.getvalue())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["row", "status", "seconds", "log"])
    for r in rows:
        rc, dt, log = results[r]
        w.writerow([r, "ok" if rc == 0 else "failed", "%.1f" % dt, log])
    write_atomically(os.path.join(out, "batch.csv"), buf.getvalue())
    failed = [r for r in rows if results[r][0] != 0]
    print("run_batch: %d ok, %d failed; %s" % (
        len(rows) - len(failed), len(failed),
        os.path.join(out, "measurements.csv")))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
