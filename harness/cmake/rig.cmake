# The rig loop, its backends and the UDP plant server (included by
# harness/CMakeLists.txt). C11 for <stdatomic.h> and _Static_assert.
#
#   heli_rig            the real-time loop (backends sim, udp; quanser only
#                       with -DQUANSER_SDK_DIR=<dir with hil.h>)
#   heli_plant_server   the simulated rig behind UDP on 127.0.0.1
#   heli_rig_qdouble    heli_rig with the quanser backend built against the
#                       TEST DOUBLE harness/tests/quanser_double (call-order tests)
find_package(Threads REQUIRED)

set(HELI_RIG_DIR "${CMAKE_CURRENT_SOURCE_DIR}/src/rig")
add_library(heli_rig_common STATIC
  ${HELI_RIG_DIR}/sensing.c
  ${HELI_RIG_DIR}/plant_model.c
  ${HELI_RIG_DIR}/packet.c
  ${HELI_RIG_DIR}/io_common.c
  ${HELI_RIG_DIR}/io_sim.c
  ${HELI_RIG_DIR}/io_udp.c
  ${HELI_RIG_DIR}/json_out.c
  ${CMAKE_CURRENT_SOURCE_DIR}/src/rig_step.c)
target_link_libraries(heli_rig_common PUBLIC heli_core heli_cjson Threads::Threads m)
set_target_properties(heli_rig_common PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)

set(QUANSER_SDK_DIR "" CACHE PATH "Quanser HIL SDK / QUARC directory holding hil.h (empty: no quanser backend)")

function(heli_rig_executable name)
  # heli_rig_executable(<name> <quanser: ON|OFF> [include dir] [extra sources/libs...])
  add_executable(${name} ${HELI_RIG_DIR}/rig_main.c ${HELI_RIG_DIR}/rig.c ${HELI_RIG_DIR}/rig_log.c
                 ${HELI_RIG_DIR}/rig_stats.c ${HELI_RIG_DIR}/rig_signals.c ${HELI_RIG_DIR}/io_quanser.c ${ARGN})
  target_link_libraries(${name} PRIVATE heli_rig_common heli_cli)
  set_target_properties(${name} PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
endfunction()

# SAFETY: a heli_rig that can drive the real rig never has the test hooks (fault injection).
if(QUANSER_SDK_DIR AND HELI_TEST_HOOKS)
  message(FATAL_ERROR "HELI_TEST_HOOKS=ON and QUANSER_SDK_DIR=${QUANSER_SDK_DIR}: the test hooks are never built "
                      "into a rig loop with the real Quanser backend; configure the rig build without HELI_TEST_HOOKS")
endif()

if(QUANSER_SDK_DIR)
  find_path(QUANSER_HIL_INCLUDE hil.h PATHS "${QUANSER_SDK_DIR}" PATH_SUFFIXES include NO_DEFAULT_PATH)
  find_library(QUANSER_HIL_LIB NAMES hil PATHS "${QUANSER_SDK_DIR}" PATH_SUFFIXES lib lib64 NO_DEFAULT_PATH)
  find_library(QUANSER_COMMON_LIB NAMES quanser_common PATHS "${QUANSER_SDK_DIR}" PATH_SUFFIXES lib lib64
               NO_DEFAULT_PATH)
  if(NOT QUANSER_HIL_INCLUDE OR NOT QUANSER_HIL_LIB)
    message(FATAL_ERROR "QUANSER_SDK_DIR=${QUANSER_SDK_DIR}: hil.h or libhil not found")
  endif()
  heli_rig_executable(heli_rig)
  target_compile_definitions(heli_rig PRIVATE HELI_HAVE_QUANSER=1)
  target_include_directories(heli_rig PRIVATE "${QUANSER_HIL_INCLUDE}")
  target_link_libraries(heli_rig PRIVATE ${QUANSER_HIL_LIB} ${QUANSER_COMMON_LIB})
  message(STATUS "heli: rig loop with the quanser backend (${QUANSER_HIL_INCLUDE}) -- never run on hardware by us")
else()
  heli_rig_executable(heli_rig)
endif()

# The quanser backend against our test double (never the real SDK).
set(HELI_QDOUBLE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/tests/quanser_double")
heli_rig_executable(heli_rig_qdouble ${HELI_QDOUBLE_DIR}/hil_double.c)
target_compile_definitions(heli_rig_qdouble PRIVATE HELI_HAVE_QUANSER=1)
target_include_directories(heli_rig_qdouble PRIVATE "${HELI_QDOUBLE_DIR}")

add_executable(heli_plant_server ${HELI_RIG_DIR}/plant_server.c)
target_link_libraries(heli_plant_server PRIVATE heli_rig_common heli_cli)
set_target_properties(heli_plant_server PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
