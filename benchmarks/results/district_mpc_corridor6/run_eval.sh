#!/bin/bash
# evaluation: central vs district MPC (corridor:6), under lock B; as many of seeds 1-20 as fit
# before 10:13 UTC at ~60 s per seed (both controllers)
cd /tmp/dmpc
. /work/venv/bin/activate
export PYTHONPATH=/work/wt_district OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
CTRL=${CTRL:-sindyc-mpc:model.json,district-mpc:model.json:2}
DUR=${DUR:-1800}
NOW=$(date +%s); END=$(date -d "10:13" +%s)
N=$(( (END - NOW) / 60 )); [ $N -gt 20 ] && N=20; [ $N -lt 5 ] && N=5
echo "start $(date -u +%T) $(uptime)" > eval.log
echo "controllers $CTRL duration $DUR seeds 1-$N" >> eval.log
S=$(date +%s)
rampnet compare --scenario corridor:6 --controllers $CTRL --seeds $(seq -s, 1 $N) --duration $DUR --jobs 1 --no-progress --out eval >> eval.log 2>&1
echo "exit $? done $(date -u +%T) wall $(( $(date +%s)-S )) s $(uptime)" >> eval.log
