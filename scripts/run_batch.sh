#!/bin/sh
# Every row of a folder through scripts/run_row.sh, N rows at a time:
#   scripts/run_batch.sh ROWS_DIR OUT_DIR [-j N]
# One combined OUT_DIR/measurements.csv with a `row` column and
# OUT_DIR/batch.csv (status per row). See scripts/batch.py.
exec /usr/bin/python3 "$(dirname "$0")/batch.py" "$@"
