#!/bin/bash
# training runs + identification (corridor:6), under lock B
set -e
cd /tmp/dmpc
. /work/venv/bin/activate
export PYTHONPATH=/work/wt_district OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
echo "start $(date -u +%T) $(uptime)" > train.log
S=$(date +%s)
rampnet compare --scenario corridor:6 --controllers alinea --seeds 101,102,103,104,105 --dither 100 --jobs 1 --no-progress --out train >> train.log 2>&1
M=$(date +%s)
echo "train runs done $(date -u +%T) wall $((M-S)) s $(uptime)" >> train.log
rampnet identify --data train --library local --scenario corridor:6 --out model.json >> train.log 2>&1 || true
E=$(date +%s)
echo "identify done $(date -u +%T) wall $((E-M)) s $(uptime)" >> train.log
