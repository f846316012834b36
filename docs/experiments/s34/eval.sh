# The shipped estimator with the verifier file $PVW in place of its own (the s26 factory
# `new`), every pose returned, on the tuning (800000), held-out (950000; 300 + 300 each,
# the two side by side on the two cores) and new (960000, 1000 + 1000) frames; then the
# counts beside the shipped estimator's files of the thirty-second session
# (/tmp/lp-s32/xs_*_on_rule.json, `docs/experiments/s32/README.md`).
# usage: PVW=/work/runs/s34pv.pt THR=0.48 TAG=_s34 bash docs/experiments/s34/eval.sh
set -e
OUT=${OUT:-/tmp/lp-s34}; TAG=${TAG:-_s34}; export PVW OUT TAG
SEED=800000 bash docs/experiments/s26/eval.sh new > $OUT.800000.log 2>&1 &
SEED=950000 bash docs/experiments/s26/eval.sh new > $OUT.950000.log 2>&1
wait
N=1000 NEG=1000 SEED=960000 bash docs/experiments/s26/eval.sh new > $OUT.960000.log 2>&1
C=docs/experiments/s22/combine.py; B=/tmp/lp-s32/xs
for s in 800000 950000 960000; do
  /work/venv/bin/python $C shipped=0.5008:${B}_${s}_on_rule.json new=${THR}:$OUT/pv_${s}_new$TAG.json --k=3,6,10,20
done
/work/venv/bin/python $C shipped=0.5008:${B}_800000_on_rule.json,${B}_950000_on_rule.json,${B}_960000_on_rule.json \
  new=${THR}:$OUT/pv_800000_new$TAG.json,$OUT/pv_950000_new$TAG.json,$OUT/pv_960000_new$TAG.json --k=8,16,24,32,48,64
