#!/usr/bin/env bash
# A data set built by a Dask scheduler and two workers started as separate processes on
# 127.0.0.1 is the same file, byte for byte, as the one built in one process (docs/cdi.md).
set -euxo pipefail
cd "$(dirname "$0")/.."
OUT=${TMPDIR:-/tmp}
B=.venv/bin
export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False
$B/dask scheduler --host 127.0.0.1 --port 18787 --dashboard-address 127.0.0.1:18788 \
    > $OUT/dask-sched.log 2>&1 &
S=$!
trap 'kill $(jobs -p) 2>/dev/null' EXIT
sleep 8
$B/dask worker tcp://127.0.0.1:18787 --host 127.0.0.1 --nthreads 1 --memory-limit 0 --no-dashboard > $OUT/dask-w1.log 2>&1 &
$B/dask worker tcp://127.0.0.1:18787 --host 127.0.0.1 --nthreads 1 --memory-limit 0 --no-dashboard > $OUT/dask-w2.log 2>&1 &
sleep 10
# the dashboard's view while the runs go: tasks processing on the workers (counts.json)
(while true; do curl -s http://127.0.0.1:18788/json/counts.json; echo; sleep 1; done) \
    > "$OUT/dask-dashboard.jsonl" &
time $B/safehrc train dataset --config config/planar3.yaml --runs 4 --run-s 10 --seed 5 --quiet --out $OUT/ds-tcp.npz --cluster tcp://127.0.0.1:18787
time $B/safehrc train dataset --config config/planar3.yaml --runs 4 --run-s 10 --seed 5 --quiet --out $OUT/ds-pool.npz --jobs 1
cmp "$OUT/ds-tcp.npz" "$OUT/ds-pool.npz" && echo IDENTICAL
grep -c '"processing": [12]' "$OUT/dask-dashboard.jsonl" | sed 's/$/ dashboard samples with runs processing/'
