# Flocking through the `cvgnn` command against files written before the task interface
# (tests/sim/data/flocking_reference/README.md): every byte must be the same, with the
# command's default task or, given -DTASK=flocking, with --task flocking. The references were written by the
# GCC build; another compiler (the clang sanitizer builds) may round the summary's
# 17-digit statistics differently in the last place, so with -DEXACT=OFF summary.json is
# compared number by number to 1e-12 relative (PYTHON runs the comparison) and every other
# file still byte for byte.
#   cmake -DCVGNN=<cvgnn> -DDATA=<reference dir> -DWORK=<scratch dir> [-DTASK=flocking]
#         [-DEXACT=OFF -DPYTHON=<python3>] -P this
foreach(var CVGNN DATA WORK)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "flocking_reference.cmake: -D${var}=... is required")
  endif()
endforeach()
set(TASK_ARGS "")
if(DEFINED TASK)
  set(TASK_ARGS --task ${TASK})
endif()
file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}")

function(run)
  execute_process(COMMAND "${CVGNN}" ${ARGN} WORKING_DIRECTORY "${WORK}" RESULT_VARIABLE rc
                  OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "cvgnn ${ARGN} failed (${rc}):\n${out}\n${err}")
  endif()
endfunction()

function(same produced reference)
  execute_process(COMMAND "${CMAKE_COMMAND}" -E compare_files "${WORK}/${produced}"
                          "${DATA}/${reference}" RESULT_VARIABLE differ)
  if(differ)
    message(FATAL_ERROR "${produced} differs from the reference ${DATA}/${reference}")
  endif()
  message(STATUS "${produced}: the same bytes as ${reference}")
endfunction()

set(short_training --layers 2 --width 4 --episodes 3 --updates 5 --validate-every 0 --threads 1)
run(train ${TASK_ARGS} --arch invariant ${short_training} --out inv.cvgnn)
run(train ${TASK_ARGS} --arch baseline ${short_training} --out base.cvgnn)
same(inv.cvgnn inv.cvgnn)
same(base.cvgnn base.cvgnn)
# The reference files were evaluated from their own model file: evaluate that one.
file(COPY_FILE "${DATA}/inv.cvgnn" "${WORK}/inv.cvgnn")
run(eval ${TASK_ARGS} --model inv.cvgnn --episodes 2 --steps 30 --out ev_inv --threads 1)
same(ev_inv/variance.csv eval_invariant_variance.csv)
if(NOT DEFINED EXACT OR EXACT)
  same(ev_inv/summary.json eval_invariant_summary.json)
else()
  execute_process(COMMAND "${PYTHON}" -c [=[
import json, math, sys
def same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-300)
    return a == b
sys.exit(0 if same(json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))) else 1)
]=] "${WORK}/ev_inv/summary.json" "${DATA}/eval_invariant_summary.json" RESULT_VARIABLE differ)
  if(differ)
    message(FATAL_ERROR "ev_inv/summary.json differs from the reference beyond 1e-12")
  endif()
  message(STATUS "ev_inv/summary.json: the reference's numbers to 1e-12")
endif()
run(eval ${TASK_ARGS} --controller nominal --episodes 2 --steps 30 --out ev_nom --threads 1)
same(ev_nom/variance.csv eval_nominal_variance.csv)
run(rollout ${TASK_ARGS} --model inv.cvgnn --steps 20 --out rollout.csv --threads 1)
file(SHA256 "${WORK}/rollout.csv" digest)
file(READ "${DATA}/rollout_invariant.csv.sha256" expected)
string(STRIP "${expected}" expected)
if(NOT digest STREQUAL expected)
  message(FATAL_ERROR "rollout.csv has SHA-256 ${digest}, the reference ${expected}")
endif()
message(STATUS "rollout.csv: the reference's SHA-256")
