# The C harness: scenario reader, control-law wrapper, closed-loop simulator
# (and, through cmake/rig.cmake, the rig loop). Built from generated/ alone.
#
#   cmake -S harness -B build/harness-equiv -DHELI_BUILD=equiv   # tests: bit-identical to CasADi
#   cmake -S harness -B build/harness-rig   -DHELI_BUILD=rig     # the rig build
#   cmake --build build/harness-equiv -j2
#
# HELI_BUILD=equiv: -O2 -ffp-contract=off (no fused multiply-adds: the
#   generated C then equals the CasADi evaluator bit for bit).
# HELI_BUILD=rig:   -O2, plus -march=${HELI_MARCH} when HELI_MARCH is set
#   (e.g. -DHELI_MARCH=native). FMA contraction is then allowed and results
#   differ from the evaluator by a few ulps; not used by the tests.
# HELI_GENERATED_DIR: the generated/ to build from (default ../generated).
# HELI_TEST_HOOKS (OFF): TEST ONLY. ON compiles the fault-injection test hooks
#   (heli_rig --inject-nan and HELI_RIG_INJECT_STALL, heli_plant_server's
#   --drop-every/--fault-jump-at/--stop-answering-at/--die-at, heli_sim's
#   --fault-*) through the compile definition HELI_TEST_HOOKS, the only way
#   they exist. OFF (the default, and what a build for the real rig uses):
#   no hook code, option or environment read is compiled. The tests build
#   -DHELI_BUILD=rig -DHELI_TEST_HOOKS=ON in build/harness-rig-test
#   (tools/harness.py "rig-test"). Refused together with QUANSER_SDK_DIR.
cmake_minimum_required(VERSION 3.19)  # string(JSON ...)
project(heli_harness C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

# ---- configuration ---------------------------------------------------------
set(_heli_default_build equiv)
if(CMAKE_BUILD_TYPE MATCHES "^(equiv|rig)$")
  set(_heli_default_build ${CMAKE_BUILD_TYPE})
endif()
set(HELI_BUILD ${_heli_default_build} CACHE STRING "equiv (bit-identical to CasADi) or rig")
set_property(CACHE HELI_BUILD PROPERTY STRINGS equiv rig)
if(NOT HELI_BUILD MATCHES "^(equiv|rig)$")
  message(FATAL_ERROR "HELI_BUILD must be equiv or rig, got '${HELI_BUILD}'")
endif()
set(HELI_MARCH "" CACHE STRING "rig build only: value of -march= (empty: none)")
option(HELI_TEST_HOOKS "TEST ONLY: compile the fault-injection test hooks (never for the real rig)" OFF)
set(HELI_GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../generated" CACHE PATH
    "directory of the generated C (python -m heli_ptc.codegen generate)")
get_filename_component(HELI_GENERATED_DIR "${HELI_GENERATED_DIR}" ABSOLUTE)

# Our flags replace CMake's per-build-type defaults.
set(CMAKE_C_FLAGS_EQUIV "")
set(CMAKE_C_FLAGS_RIG "")
set(CMAKE_C_FLAGS_RELEASE "")
set(CMAKE_C_FLAGS_DEBUG "")
set(CMAKE_C_FLAGS_RELWITHDEBINFO "")
set(CMAKE_C_FLAGS_MINSIZEREL "")
if(HELI_BUILD STREQUAL "equiv")
  set(HELI_OPT_FLAGS -O2 -ffp-contract=off)
else()
  set(HELI_OPT_FLAGS -O2)
  if(HELI_MARCH)
    list(APPEND HELI_OPT_FLAGS -march=${HELI_MARCH})
  endif()
endif()
set(HELI_STRICT_FLAGS -Wall -Wextra -Werror -pedantic)
message(STATUS "heli: HELI_BUILD=${HELI_BUILD}, flags ${HELI_OPT_FLAGS}, generated ${HELI_GENERATED_DIR}")
if(HELI_TEST_HOOKS)
  message(STATUS "heli: HELI_TEST_HOOKS=ON: the test hooks are compiled in (a test build, never for the real rig)")
endif()

# ---- manifest integrity: generated/ must be exactly what codegen wrote --------
set(_manifest "${HELI_GENERATED_DIR}/manifest.json")
if(NOT EXISTS "${_manifest}")
  message(FATAL_ERROR "${_manifest} is missing; run make generate")
endif()
file(READ "${_manifest}" _manifest_text)
string(JSON HELI_MANIFEST_INPUT_HASH ERROR_VARIABLE _jerr GET "${_manifest_text}" input_hash)
if(_jerr)
  message(FATAL_ERROR "generated/manifest.json: no input_hash (${_jerr}); run make generate")
endif()
string(JSON _nout ERROR_VARIABLE _jerr LENGTH "${_manifest_text}" outputs)
if(_jerr OR _nout EQUAL 0)
  message(FATAL_ERROR "generated/manifest.json: no outputs (${_jerr}); run make generate")
endif()
set(_watch "${_manifest}")
math(EXPR _last "${_nout} - 1")
foreach(i RANGE ${_last})
  string(JSON _name MEMBER "${_manifest_text}" outputs ${i})
  string(JSON _want GET "${_manifest_text}" outputs "${_name}")
  set(_file "${HELI_GENERATED_DIR}/${_name}")
  list(APPEND _watch "${_file}")
  if(NOT EXISTS "${_file}")
    message(FATAL_ERROR "generated/${_name} is missing (listed in manifest.json); run make generate")
  endif()
  file(SHA256 "${_file}" _have)
  if(NOT _have STREQUAL _want)
    message(FATAL_ERROR "generated/${_name} does not match manifest.json; run make generate")
  endif()
endforeach()
# Re-run this check whenever a generated file or the manifest changes.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_watch})

# ---- heli_core: generated C + scenario reader + law wrapper -------------------
# The scenario reader parses JSON itself (src/json_reader.c: Python's json
# grammar and error reports), so no JSON library is linked.
file(GLOB HELI_GENERATED_SOURCES CONFIGURE_DEPENDS "${HELI_GENERATED_DIR}/*.c")
list(FILTER HELI_GENERATED_SOURCES EXCLUDE REGEX "_f32\\.c$")  # the float32 variant: heli_period_f32 below
set_source_files_properties(${HELI_GENERATED_SOURCES} PROPERTIES
  COMPILE_OPTIONS "-Wno-unused-parameter")
# Reading a scenario is bit-identical to Python's in every build: no fused multiply-adds in the
# conversion and the reader's checks, even in a rig build with -march (review finding).
set_property(SOURCE src/scenario.c "${HELI_GENERATED_DIR}/heli_scenario_vectors.c" APPEND PROPERTY
             COMPILE_OPTIONS -ffp-contract=off)
# Per-file options of the generated C (codegen/exports.py COMPILE_OPTIONS, written into manifest.json):
# appended after a target's own, so they win (the sampled-loop maps at -O1: a faster build, the same results).
string(JSON _ncopt ERROR_VARIABLE _jerr LENGTH "${_manifest_text}" compile_options)
if(NOT _jerr AND _ncopt GREATER 0)
  math(EXPR _last "${_ncopt} - 1")
  foreach(i RANGE ${_last})
    string(JSON _name MEMBER "${_manifest_text}" compile_options ${i})
    string(JSON _nflags LENGTH "${_manifest_text}" compile_options "${_name}")
    if(_nflags GREATER 0)
      math(EXPR _lastflag "${_nflags} - 1")
      foreach(j RANGE ${_lastflag})
        string(JSON _flag GET "${_manifest_text}" compile_options "${_name}" ${j})
        set_property(SOURCE "${HELI_GENERATED_DIR}/${_name}" APPEND PROPERTY COMPILE_OPTIONS "${_flag}")
      endforeach()
    endif()
  endforeach()
endif()
add_library(heli_core STATIC
  ${HELI_GENERATED_SOURCES}
  src/scenario.c
  src/json_reader.c
  src/law.c
  src/limit.c
  src/estimator.c
  src/common.c)
target_include_directories(heli_core PUBLIC
  "${HELI_GENERATED_DIR}"
  "${CMAKE_CURRENT_SOURCE_DIR}/include"
  "${CMAKE_CURRENT_SOURCE_DIR}/src")
target_compile_options(heli_core PUBLIC ${HELI_OPT_FLAGS} ${HELI_STRICT_FLAGS})
# (no per-edit value such as the input hash goes into the compile flags: they would rebuild everything)
target_compile_definitions(heli_core PUBLIC HELI_BUILD_NAME="${HELI_BUILD}")
# TEST ONLY: PUBLIC, so every program and the structs they share see the same definition.
if(HELI_TEST_HOOKS)
  target_compile_definitions(heli_core PUBLIC HELI_TEST_HOOKS=1)
endif()
target_link_libraries(heli_core PUBLIC m)
set_target_properties(heli_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
# Position-independent (it is linked into libheli_simulate.so), without ELF's semantic interposition: the
# generated code's helpers (casadi_fmax, casadi_fabs, ...) are called directly or inlined, not through the
# PLT (no change to any result: the same operations in the same order).
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(heli_core PRIVATE -fno-semantic-interposition)
endif()

# ---- cJSON (Debian libcjson-dev): the programs WRITE their JSON through it -----
# (reading is src/json_reader.c, the reading of Python's json module)
find_path(CJSON_INCLUDE_DIR cjson/cJSON.h)
find_library(CJSON_LIBRARY NAMES cjson)
if(NOT CJSON_INCLUDE_DIR OR NOT CJSON_LIBRARY)
  message(FATAL_ERROR "cJSON not found: install libcjson-dev (tools/bootstrap.sh does)")
endif()
add_library(heli_cjson INTERFACE)
target_include_directories(heli_cjson INTERFACE "${CJSON_INCLUDE_DIR}")
target_link_libraries(heli_cjson INTERFACE ${CJSON_LIBRARY})

# ---- the command line of every program (heli_cli.h; exit statuses: heli_exit.h) ----
# --version prints the manifest's hashes from a configured header that src/cli.c alone includes.
foreach(_key generator casadi sympy)
  string(TOUPPER ${_key} _KEY)
  string(JSON HELI_MANIFEST_${_KEY} ERROR_VARIABLE _jerr GET "${_manifest_text}" ${_key})
  if(_jerr)
    set(HELI_MANIFEST_${_KEY} "?")
  endif()
endforeach()
configure_file(cmake/heli_build_info.h.in "${CMAKE_CURRENT_BINARY_DIR}/heli_build_info/heli_build_info.h" @ONLY)
add_library(heli_cli STATIC src/cli.c)
target_include_directories(heli_cli PRIVATE "${CMAKE_CURRENT_BINARY_DIR}/heli_build_info")
target_link_libraries(heli_cli PUBLIC heli_core)

# ---- the closed-loop simulator and the reader's test program -----------------
add_executable(heli_sim src/sim_main.c src/simulate.c)
target_link_libraries(heli_sim PRIVATE heli_core heli_cli heli_cjson)

# ---- the continuous-mode simulator as a shared library (tools/sim_api.py) ------
add_library(heli_simulate SHARED src/simulate.c)
target_link_libraries(heli_simulate PRIVATE heli_core)
# ... and the limit tool (heli_sim --limit) as a call, for heli_ptc.api.limit (src/limit_api.c)
target_sources(heli_simulate PRIVATE src/limit_api.c)

add_executable(heli_test_scenario src/test_scenario.c)
target_link_libraries(heli_test_scenario PRIVATE heli_core heli_cli)

# ---- the rig loop (owned separately) ------------------------------------------
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/rig.cmake OPTIONAL)
# heli_sim --mode rig runs the rig's own period step (src/rig_step.c), sensing,
# write path and sim plant (all in heli_rig_common, shared with heli_rig);
# io_quanser.c only for heli_io_backend's symbol (returns NULL without the SDK).
target_sources(heli_sim PRIVATE src/rig/io_quanser.c)
target_link_libraries(heli_sim PRIVATE heli_rig_common)
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/hardening.cmake OPTIONAL)

# ---- float32 (issue 16): the rig's period in single precision -----------------
# heli_period_f32: generated/*_f32.c (codegen/float32.py) + period_f32/heli_period_f32.c, all float, built with
# -Wdouble-promotion -Wfloat-conversion -Werror: the library a target links (no heap, no double libm).
# heli_f32_sim: host drivers (period_f32/heli_f32_host.h) running the float32 law / period against the
# double plant, for docs/float32.md and tests/test_float32_closedloop.py.
file(GLOB HELI_GENERATED_F32_SOURCES CONFIGURE_DEPENDS "${HELI_GENERATED_DIR}/*_f32.c")
set(HELI_F32_STRICT_FLAGS ${HELI_STRICT_FLAGS} -Wdouble-promotion -Wfloat-conversion)
set_source_files_properties(${HELI_GENERATED_F32_SOURCES} PROPERTIES COMPILE_OPTIONS "-Wno-unused-parameter")
add_library(heli_period_f32 STATIC ${HELI_GENERATED_F32_SOURCES}
            "${CMAKE_CURRENT_SOURCE_DIR}/period_f32/heli_period_f32.c")
target_include_directories(heli_period_f32 PUBLIC
  "${HELI_GENERATED_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}/period_f32")
target_compile_options(heli_period_f32 PRIVATE ${HELI_OPT_FLAGS} ${HELI_F32_STRICT_FLAGS})
target_link_libraries(heli_period_f32 PUBLIC m)
set_target_properties(heli_period_f32 PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(heli_f32_host STATIC "${CMAKE_CURRENT_SOURCE_DIR}/period_f32/heli_f32_host.c")
target_link_libraries(heli_f32_host PUBLIC heli_period_f32 heli_rig_common heli_core)
# io_quanser.c only for heli_io_backend's symbol (NULL without the SDK), in every program as in heli_sim
target_sources(heli_f32_host INTERFACE "${CMAKE_CURRENT_SOURCE_DIR}/src/rig/io_quanser.c")
add_executable(heli_f32_sim "${CMAKE_CURRENT_SOURCE_DIR}/period_f32/f32_sim_main.c")
target_link_libraries(heli_f32_sim PRIVATE heli_f32_host)
# the SAFETY refusals of heli_period_f32 and its agreement with the double period (tests/test_float32_period.py)
add_executable(heli_test_period_f32 "${CMAKE_CURRENT_SOURCE_DIR}/period_f32/test_period_f32.c")
target_link_libraries(heli_test_period_f32 PRIVATE heli_f32_host)
