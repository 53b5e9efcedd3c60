#!/bin/sh
# The main job: every treemorph stage on one row, resumable.
#   scripts/run_row.sh ROW WORKSPACE [--from STAGE] [--only STAGE] [--list]
#                                    [--config FILE] [--force]
# See scripts/pipeline.py (or --help) for the stages, the configuration file
# WORKSPACE/config.json, timings.json and the logs.
exec /usr/bin/python3 "$(dirname "$0")/pipeline.py" "$@"
