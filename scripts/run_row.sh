#!/bin/sh
# The main job: every treemorph stage on one row, resumable.
#   scripts/run_row.sh ROW WORKSPACE [--from STAGE] [--only STAGE] [--list]
#                                    [--config FILE] [--force]
# See scripts/pipeline.py (or --help) for the stages, the configuration file
# WORKSPACE/config.json, timings.json and the logs. One run per workspace
# (WORKSPACE/.lock; exit status 3 when another run holds it); a killed run
# started again redoes only the stage it was in.
# exec: the pid that the lock message names is this script's.
exec /usr/bin/python3 "$(dirname "$0")/pipeline.py" "$@"
