# The processor-in-the-loop program heli_pil (src/heli_pil.c) for the Cortex-M4F
# target (QEMU mps2-an386) and for the host, from generated/ (and, for float32, the
# period harness/period_f32) alone:
#
#   cmake -S harness/embedded -B build/embedded-m4f-float32 \
#         -DCMAKE_TOOLCHAIN_FILE=harness/cmake/arm-none-eabi-cortex-m4f.cmake
#   cmake -S harness/embedded -B build/embedded-host-float32   # the same C, host compiler
#   cmake --build build/embedded-m4f-float32
#   (-DHELI_PRECISION=float64: the float64 law; soft double on the target)
#
# Targets: heli_pil (and the libm-hooked test builds heli_pil_trace on the target,
# heli_pil_replay on the host: src/pil_libm_hook.h); on the target also the probes
# heli_heap_probe and heli_double_probe (on request only).
#
# Target: -nostartfiles, our start-up and linker script (target/), no libgloss
# (no _sbrk: nothing can allocate; the heap probe target checks that malloc
# fails the link), newlib's libc and libm, -ffunction-sections with
# --gc-sections (only the law's functions of generated/ are kept), a map file
# (heli_pil.map) and -fstack-usage (.su files).
# Both builds: -O2 -ffp-contract=off (no fused multiply-adds: the same
# operations on both sides, so results differ only where libm does).
# See docs/embedded.md.
cmake_minimum_required(VERSION 3.19)
project(heli_embedded C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
foreach(cfg "" _RELEASE _DEBUG _RELWITHDEBINFO _MINSIZEREL)
  set(CMAKE_C_FLAGS${cfg} "${CMAKE_C_FLAGS_INIT}")
endforeach()

set(HELI_GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../../generated" CACHE PATH
    "directory of the generated C (python -m heli_ptc.codegen generate)")
get_filename_component(HELI_GENERATED_DIR "${HELI_GENERATED_DIR}" ABSOLUTE)
set(HELI_PRECISION "float32" CACHE STRING "the generated law's precision: float32 (generated/f32, the target's) or float64")
set_property(CACHE HELI_PRECISION PROPERTY STRINGS float32 float64)
if(NOT HELI_PRECISION MATCHES "^(float32|float64)$")
  message(FATAL_ERROR "HELI_PRECISION must be float32 or float64, got '${HELI_PRECISION}'")
endif()
if(NOT EXISTS "${HELI_GENERATED_DIR}/manifest.json")
  message(FATAL_ERROR "${HELI_GENERATED_DIR}/manifest.json is missing; run make generate")
endif()
set(HELI_PERIOD_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../period_f32")

set(HELI_OPT_FLAGS -O2 -ffp-contract=off)
set(HELI_STRICT_FLAGS -Wall -Wextra -Werror -pedantic)
if(HELI_PRECISION STREQUAL "float32")
  list(APPEND HELI_STRICT_FLAGS -Wdouble-promotion -Wfloat-conversion)
endif()

# The law: the files of the exports of heli_reference and heli_ctrl_step in the
# manifest's variant of HELI_PRECISION (manifest.json "variants": precision, real,
# suffix, exports with "of" = the float64 export they are a variant of) and the
# variant's typed wrappers (heli_api<suffix>.c). float32 also builds the period (harness/period_f32) and the
# variant's other files (its layout check names them). References nothing else uses
# are discarded by --gc-sections.
set(HELI_LAW_OF heli_reference heli_ctrl_step)
file(READ "${HELI_GENERATED_DIR}/manifest.json" _manifest)
string(JSON _nvar ERROR_VARIABLE _jerr LENGTH "${_manifest}" variants)
if(_jerr)
  message(FATAL_ERROR "generated/manifest.json has no variants (${_jerr}); run make generate")
endif()
math(EXPR _last "${_nvar} - 1")
foreach(i RANGE ${_last})
  string(JSON _prec GET "${_manifest}" variants ${i} precision)
  if(_prec STREQUAL HELI_PRECISION)
    set(_var ${i})
    string(JSON HELI_VARIANT_SUFFIX GET "${_manifest}" variants ${i} suffix)
    string(JSON HELI_PIL_REAL GET "${_manifest}" variants ${i} real)
  endif()
endforeach()
if(NOT DEFINED _var)
  message(FATAL_ERROR "generated/manifest.json has no ${HELI_PRECISION} variant; run make generate")
endif()
# the variant's typed wrappers: heli_api<suffix>.c (codegen/api.py)
set(HELI_LAW_SOURCES "${HELI_GENERATED_DIR}/heli_api${HELI_VARIANT_SUFFIX}.c")
set(HELI_VARIANT_SOURCES ${HELI_LAW_SOURCES})
string(JSON _nexp LENGTH "${_manifest}" variants ${_var} exports)
math(EXPR _last "${_nexp} - 1")
foreach(i RANGE ${_last})
  string(JSON _of GET "${_manifest}" variants ${_var} exports ${i} of)
  string(JSON _file GET "${_manifest}" variants ${_var} exports ${i} file)
  list(APPEND HELI_VARIANT_SOURCES "${HELI_GENERATED_DIR}/${_file}")
  if(_of IN_LIST HELI_LAW_OF)
    list(APPEND HELI_LAW_SOURCES "${HELI_GENERATED_DIR}/${_file}")
  endif()
endforeach()
# generated C the variant's exports call besides libm (float32: heli_trig_f32.c, codegen/trig_f32.py)
string(JSON _nrt ERROR_VARIABLE _jerr LENGTH "${_manifest}" variants ${_var} runtime)
if(_jerr)
  message(FATAL_ERROR "generated/manifest.json: the ${HELI_PRECISION} variant has no runtime list (${_jerr}); run make generate")
endif()
if(_nrt GREATER 0)
  math(EXPR _last "${_nrt} - 1")
  foreach(i RANGE ${_last})
    string(JSON _file GET "${_manifest}" variants ${_var} runtime ${i})
    list(APPEND HELI_VARIANT_SOURCES "${HELI_GENERATED_DIR}/${_file}")
    list(APPEND HELI_LAW_SOURCES "${HELI_GENERATED_DIR}/${_file}")
  endforeach()
endif()
list(REMOVE_DUPLICATES HELI_LAW_SOURCES)
list(REMOVE_DUPLICATES HELI_VARIANT_SOURCES)
set(HELI_LAW_INCLUDES "${HELI_GENERATED_DIR}")
set(HELI_PIL_DEFS HELI_PIL_REAL=${HELI_PIL_REAL})
if(HELI_PRECISION STREQUAL "float32")
  # the period library links the whole variant (its init runs the variant's layout check)
  set(HELI_LAW_SOURCES ${HELI_VARIANT_SOURCES} "${HELI_PERIOD_DIR}/heli_period_f32.c")
  list(APPEND HELI_LAW_INCLUDES "${HELI_PERIOD_DIR}")
  list(APPEND HELI_PIL_DEFS HELI_PIL_F32=1)
endif()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${HELI_GENERATED_DIR}/manifest.json")
message(STATUS "heli_embedded: ${HELI_PRECISION} (${HELI_PIL_REAL}): ${HELI_LAW_SOURCES}")

set(HELI_SECTIONS -ffunction-sections -fdata-sections)
set(HELI_PIL_HOOK "${CMAKE_CURRENT_SOURCE_DIR}/src/pil_libm_hook.h")

# heli_law_lib(<lib> [HOOK]): the law's sources as a static library; HOOK: with the
# libm test hook force-included (src/pil_libm_hook.h; PIL test builds only).
function(heli_law_lib lib)
  add_library(${lib} STATIC ${HELI_LAW_SOURCES})
  target_include_directories(${lib} PUBLIC ${HELI_LAW_INCLUDES})
  target_compile_options(${lib} PRIVATE ${HELI_OPT_FLAGS} ${HELI_STRICT_FLAGS} -Wno-unused-parameter
                         ${HELI_SECTIONS} ${HELI_TARGET_COMPILE})
  if("HOOK" IN_LIST ARGN)
    target_compile_options(${lib} PRIVATE -include "${HELI_PIL_HOOK}")
  endif()
endfunction()

# heli_pil_program(<exe> <law lib> <port source> [TRACE|REPLAY])
function(heli_pil_program exe lawlib port)
  add_executable(${exe} src/heli_pil.c ${port})
  target_include_directories(${exe} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src")
  target_compile_options(${exe} PRIVATE ${HELI_OPT_FLAGS} ${HELI_STRICT_FLAGS} ${HELI_SECTIONS}
                         ${HELI_TARGET_COMPILE})
  target_compile_definitions(${exe} PRIVATE ${HELI_PIL_DEFS})
  if("TRACE" IN_LIST ARGN OR "REPLAY" IN_LIST ARGN)
    target_sources(${exe} PRIVATE src/pil_libm.c)
    target_compile_definitions(${exe} PRIVATE $<IF:$<IN_LIST:TRACE,${ARGN}>,HELI_PIL_LIBM_TRACE,HELI_PIL_LIBM_REPLAY>)
  endif()
  target_link_libraries(${exe} PRIVATE ${lawlib})
  target_link_options(${exe} PRIVATE -Wl,--gc-sections)
endfunction()

if(CMAKE_CROSSCOMPILING)
  set(HELI_TARGET_DIR "${CMAKE_CURRENT_SOURCE_DIR}/target")
  set(HELI_LINKER_SCRIPT "${HELI_TARGET_DIR}/mps2_an386.ld")
  set(HELI_TARGET_COMPILE -fstack-usage)
  add_library(heli_target_rt STATIC target/startup.c target/semihost.c)
  target_include_directories(heli_target_rt PUBLIC "${HELI_TARGET_DIR}")
  target_compile_options(heli_target_rt PRIVATE ${HELI_OPT_FLAGS} ${HELI_STRICT_FLAGS} ${HELI_SECTIONS}
                         ${HELI_TARGET_COMPILE})

  # the image's link: our start-up and script, a map, newlib's libm and libc and libgcc,
  # deliberately no libgloss (no system calls, no _sbrk: nothing can allocate)
  function(heli_target_link tgt)
    set_target_properties(${tgt} PROPERTIES SUFFIX ".elf" LINK_DEPENDS "${HELI_LINKER_SCRIPT}")
    # no stdio at all: the period's layout check is heli_api_f32_layout_find (newlib's snprintf allocates,
    # and an image that referenced it would fail this no-heap link)
    target_link_options(${tgt} PRIVATE -nostartfiles -T "${HELI_LINKER_SCRIPT}" -Wl,--gc-sections
                        "-Wl,-Map=$<TARGET_FILE_DIR:${tgt}>/${tgt}.map")
    target_link_libraries(${tgt} PRIVATE heli_target_rt -Wl,--start-group m c gcc -Wl,--end-group)
  endfunction()

  heli_law_lib(heli_law)
  heli_law_lib(heli_law_hooked HOOK)
  heli_pil_program(heli_pil heli_law target/pil_port_m4.c)
  heli_target_link(heli_pil)
  heli_pil_program(heli_pil_trace heli_law_hooked target/pil_port_m4.c TRACE)
  heli_target_link(heli_pil_trace)

  # must FAIL to link (tests/test_embedded_qemu.py): malloc needs _sbrk, which is absent
  add_executable(heli_heap_probe EXCLUDE_FROM_ALL probe/heap_probe.c)
  heli_target_link(heli_heap_probe)
  # must show double libm and soft-double symbols (the positive control of the float32 image's check)
  add_executable(heli_double_probe EXCLUDE_FROM_ALL probe/double_probe.c)
  heli_target_link(heli_double_probe)
else()
  set(HELI_TARGET_COMPILE "")
  heli_law_lib(heli_law)
  heli_law_lib(heli_law_hooked HOOK)
  heli_pil_program(heli_pil heli_law src/pil_port_host.c)
  target_link_libraries(heli_pil PRIVATE m)
  heli_pil_program(heli_pil_replay heli_law_hooked src/pil_port_host.c REPLAY)
  target_link_libraries(heli_pil_replay PRIVATE m)
endif()

# The static check (docs/static-analysis.md): cmake --build <dir> --target cppcheck
add_custom_target(cppcheck COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/static-analysis/cppcheck.sh" USES_TERMINAL
                  COMMENT "cppcheck and its MISRA addon over the target code")
