#!/usr/bin/env bash
# Regenerate the kept reports of the default study (the example sweeps and the Section IV runs at
# the hinge and the MJX level).
#
#   reports/regenerate.sh
#
# Results go to results/ (ignored by git); a study whose results are complete is not recomputed
# (`uavland sweep --resume` computes only missing chunks). Then, per study,
#   uavland report results/NAME --out reports/NAME
# reads only the stored results, and reports/index.html links the studies. Set UAVLAND / PYTHON
# to use another interpreter (e.g. UAVLAND="python -m uavland_jax.cli"), STUDIES to pick studies,
# TUNES to pick the pole-tuning studies (reports/tune/NAME, from the tuning config tunes/NAME.toml).
#
# On a 2-core x86 CPU the stability_region and robustness sweeps take 41 s and 26 s, the MJX run
# about 80 s. Benchmark raw output (reports/benchmarks/) is not a study and is not rebuilt here:
# docs/performance.md names the command behind each figure.
set -euo pipefail
cd "$(dirname "$0")/.."
UAVLAND=${UAVLAND:-uavland}
PYTHON=${PYTHON:-python}
STUDIES=${STUDIES:-"paper paper_hinge poles_model_free poles_coupled poles_decoupling stability_region robustness"}
for name in $STUDIES; do
  $UAVLAND sweep "sweeps/$name.toml" --out "results/$name" --resume
  $UAVLAND report "results/$name" --out "reports/$name"
done
[ -f results/section4/timeseries.parquet ] || $UAVLAND paper --out results/section4
$UAVLAND report results/section4 --out reports/section4
# The MJX level (arm + UAV). Its 75 s x 3 controllers series is 3 MB of
# parquet, so, like section4, the run goes to results/ (fig_*.png there) and the kept report,
# drawn from it, to reports/paper_mjx.
[ -f results/paper_mjx/timeseries.parquet ] || $UAVLAND paper --level mjx --out results/paper_mjx
$UAVLAND report results/paper_mjx --out reports/paper_mjx
# Pole tuning (`uavland tune`; about 40 s, 80 s and 3 min on a 2-core x86 CPU). The tuner writes
# its own report files; the kept ones are copied from results/tune/NAME.
TUNES=${TUNES:-"model_free decoupling decoupling_attitude"}
for name in $TUNES; do
  [ -f "results/tune/$name/tuned.json" ] || $UAVLAND tune "tunes/$name.toml" --out "results/tune/$name"
  mkdir -p "reports/tune/$name"
  for f in convergence.png evaluation.md evaluation.parquet history.parquet tuned.json; do
    cp "results/tune/$name/$f" "reports/tune/$name/$f"
  done
done
# Operability envelopes (`uavland envelope`; about 7, 17 and 33 min on a shared 2-core x86 CPU). The
# kept pages also hold the study's manifest.json, cells.parquet and compare.parquet.
for name in ${ENVELOPES:-"envelope_sea envelope_wind envelope_sea_mjx"}; do
  [ -f "results/$name/manifest.json" ] || $UAVLAND envelope "sweeps/$name.toml" --out "results/$name" --no-report
  $UAVLAND envelope --report-only --out "results/$name" --report "reports/$name" --force
  cp "results/$name/manifest.json" "results/$name/cells.parquet" "results/$name/compare.parquet" "reports/$name/"
done
$PYTHON -c "from uavland_jax.report import write_index; print(write_index('reports'))"
