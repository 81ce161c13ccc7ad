#!/usr/bin/env bash
# The whole pytest suite, each tests/core file in a pytest process of its own, then the rest in
# one process. Why: in the clean-clone suite on the 2-core machine, one long pytest process
# crashed inside XLA (SIGABRT in test_mjx_patches, then SIGSEGV in test_model's 30-step gradient)
# after ~45 % of the suite had compiled its graphs into it; each of those tests passes in a fresh
# process. The persistent XLA cache (JAX_COMPILATION_CACHE_DIR) lets later files reuse graphs.
#
# The groups run in two lanes at once (EXECHOI_TEST_LANES=1: one after another). Why: one lane
# kept the 2 cores ~1.5 busy (XLA compiles mostly on one thread; the service tests mostly wait
# on workers, leases and servers): 2947 s for the suite on a quiet 2-core machine (session 14),
# and the CI machine of stop 24 ran the same groups 1.7–2.5x slower, past its 5400 s. Lane A
# holds the service/reliability/UI process (the only one with servers, PostgreSQL and a
# browser) and the Ray, execute, batch-hang and hand-hold files; lane B the other core files —
# about half the measured time each (clean clone, session 26: A 1688 s, B 1920 s with the
# hand-hold file's 97 s in B; so it moved to A). No two lanes share a database, a port or Ray; the prior cache and the
# XLA cache are shared (core.nets.save_prior renames files into place; a torn XLA cache read
# falls back to compiling).
set -u
BIN=${BIN:-.venv/bin}
LANES=${EXECHOI_TEST_LANES:-2}
RES=$(mktemp -d)
trap 'rm -rf "$RES"' EXIT
start_all=$SECONDS

run() {  # one pytest process; its exit code goes to $RES/codes
  local t0=$SECONDS rc
  "$BIN/python" -m pytest --durations=8 "$@" ${PYTEST_ARGS:-}
  rc=$?
  echo "group time: $* $((SECONDS - t0)) s (suite so far $((SECONDS - start_all)) s)"
  echo "$rc $*" >>"$RES/codes"
}

lane() {  # lane NAME GROUP...: the groups one after another (a group is a word list)
  local name=$1 g
  shift
  for g in "$@"; do
    run $g
  done 2>&1 | sed -u "s/^/[$name] /"
}

A=("tests --ignore=tests/core" tests/core/test_executors.py tests/core/test_execute.py
   tests/core/test_cpu_batch_hang.py tests/core/test_hand_holds.py)
B=()
for f in tests/core/test_*.py; do
  case " ${A[*]} " in *" $f "*) ;; *) B+=("$f") ;; esac
done

if [ "$LANES" -ge 2 ]; then
  lane A "${A[@]}" &
  lane B "${B[@]}" &
  wait
else
  lane - "${B[@]}" "${A[@]}"
fi

status=0
ran=0
while read -r rc group; do
  case $rc in
    0) ran=1 ;;
    5) ;;  # nothing collected in this group (e.g. -k): not a failure by itself
    *) status=1; echo "FAILED group: $group (exit $rc)" ;;
  esac
done <"$RES/codes"
echo "suite time: $((SECONDS - start_all)) s in $LANES lane(s)"
groups=$((${#A[@]} + ${#B[@]}))
if [ "$(wc -l <"$RES/codes")" -ne "$groups" ]; then  # a lane died before a group reported
  echo "only $(wc -l <"$RES/codes") of $groups groups reported an exit code: failing"; exit 1
fi
if [ "$ran" -eq 0 ]; then echo "pytest collected no tests: failing"; exit 1; fi
exit $status
