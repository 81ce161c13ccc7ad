#!/usr/bin/env bash
# The whole pytest suite, each tests/core file in a pytest process of its own, then the rest in
# one process. Why: in the clean-clone suite on the 2-core machine, one long pytest process
# crashed inside XLA (SIGABRT in test_mjx_patches, then SIGSEGV in test_model's 30-step gradient)
# after ~45 % of the suite had compiled its graphs into it; each of those tests passes in a fresh
# process. The persistent XLA cache (JAX_COMPILATION_CACHE_DIR) lets later files reuse graphs.
set -u
BIN=${BIN:-.venv/bin}
status=0
ran=0
start_all=$SECONDS
run() {
  t0=$SECONDS
  "$BIN/python" -m pytest --durations=8 "$@" ${PYTEST_ARGS:-}
  rc=$?
  echo "group time: $* $((SECONDS - t0)) s (suite so far $((SECONDS - start_all)) s)"
  case $rc in
    0) ran=1 ;;
    5) ;;  # nothing collected in this group (e.g. -k): not a failure by itself
    *) status=1; echo "FAILED group: $* (exit $rc)" ;;
  esac
}
for f in tests/core/test_*.py; do
  run "$f"
done
run tests --ignore=tests/core
if [ "$ran" -eq 0 ]; then echo "pytest collected no tests: failing"; exit 1; fi
exit $status
