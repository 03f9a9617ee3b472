# Hardening builds (included last by harness/CMakeLists.txt; issue 5).
#
#   -DHELI_SANITIZE=ON   ASan + UBSan on everything (heli_core, heli_sim,
#                        heli_test_scenario, the rig programs):
#                        -fsanitize=address,undefined -fno-sanitize-recover=all
#                        -fno-omit-frame-pointer -g. Any report aborts the program.
#   -DHELI_FUZZ=ON       libFuzzer targets fuzz_scenario (heli_scenario_parse)
#                        and fuzz_packet (heli_packet_decode), built from their
#                        sources with -fsanitize=fuzzer,address,undefined.
#                        Needs clang (CC=clang; Debian: clang libclang-rt-14-dev).
#                        Build only those targets: cmake --build B --target fuzz_scenario fuzz_packet
#   (always)             heli_alloc_probe: an LD_PRELOAD library that counts
#                        malloc/calloc/realloc/free (tests/test_hardening_sanitizers.py).
# See fuzz/README.md.
option(HELI_SANITIZE "build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(HELI_FUZZ "build the libFuzzer targets (clang only)" OFF)

set(HELI_SANITIZE_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g)

if(HELI_SANITIZE)
  message(STATUS "heli: sanitizers ON (${HELI_SANITIZE_FLAGS})")
  # PUBLIC on heli_core: every program links heli_core (directly or through
  # heli_rig_common), so compile and link flags reach all of them.
  target_compile_options(heli_core PUBLIC ${HELI_SANITIZE_FLAGS})
  target_link_options(heli_core PUBLIC -fsanitize=address,undefined)
endif()

# ---- malloc counter (LD_PRELOAD), used to show the loop does not allocate ----
add_library(heli_alloc_probe SHARED ${CMAKE_CURRENT_SOURCE_DIR}/tests/alloc_probe/alloc_probe.c)
target_compile_options(heli_alloc_probe PRIVATE -O2 -Wall -Wextra -Werror -pedantic)
target_link_libraries(heli_alloc_probe PRIVATE ${CMAKE_DL_LIBS})

# ---- libFuzzer targets ------------------------------------------------------------
if(HELI_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "HELI_FUZZ=ON needs clang (configure a fresh build dir with CC=clang); "
                        "this one uses ${CMAKE_C_COMPILER_ID}")
  endif()
  set(HELI_FUZZ_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../fuzz")
  set(HELI_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1)
  set(HELI_FUZZ_INCLUDES "${HELI_GENERATED_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}/include"
      "${CMAKE_CURRENT_SOURCE_DIR}/src")

  # the reader runs the generated conversion (heli_scenario_vectors) through the typed wrappers
  add_executable(fuzz_scenario ${HELI_FUZZ_DIR}/fuzz_scenario.c
                 ${CMAKE_CURRENT_SOURCE_DIR}/src/scenario.c ${CMAKE_CURRENT_SOURCE_DIR}/src/json_reader.c
                 ${CMAKE_CURRENT_SOURCE_DIR}/src/common.c ${HELI_GENERATED_SOURCES})
  target_include_directories(fuzz_scenario PRIVATE ${HELI_FUZZ_INCLUDES})
  target_compile_options(fuzz_scenario PRIVATE ${HELI_FUZZ_FLAGS} ${HELI_STRICT_FLAGS})
  target_link_options(fuzz_scenario PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_scenario PRIVATE m)

  add_executable(fuzz_packet ${HELI_FUZZ_DIR}/fuzz_packet.c ${CMAKE_CURRENT_SOURCE_DIR}/src/rig/packet.c)
  target_include_directories(fuzz_packet PRIVATE ${HELI_FUZZ_INCLUDES})
  target_compile_options(fuzz_packet PRIVATE ${HELI_FUZZ_FLAGS} ${HELI_STRICT_FLAGS})
  target_link_options(fuzz_packet PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_packet PRIVATE m)
  set_target_properties(fuzz_scenario fuzz_packet PROPERTIES EXCLUDE_FROM_ALL ON)
endif()

# ---- the law wrapper at its edges (tests/test_hardening_controller_edges.py) ------
add_executable(heli_law_edges ${CMAKE_CURRENT_SOURCE_DIR}/tests/law_edges/law_edges.c)
target_link_libraries(heli_law_edges PRIVATE heli_core)
