# CMake toolchain file: bare-metal Arm Cortex-M4F (hard float, single-precision FPU),
# Debian's gcc-arm-none-eabi with newlib (libnewlib-arm-none-eabi).
#
#   cmake -S harness/embedded -B build/embedded-m4f \
#         -DCMAKE_TOOLCHAIN_FILE=harness/cmake/arm-none-eabi-cortex-m4f.cmake
#
# Used by harness/embedded/CMakeLists.txt (docs/embedded.md). The CPU flags
# are the one home of the target's ABI: compile and link both see them.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR cortex-m4)

set(HELI_ARM_PREFIX "arm-none-eabi-" CACHE STRING "prefix of the cross tools")
find_program(CMAKE_C_COMPILER NAMES ${HELI_ARM_PREFIX}gcc REQUIRED)
find_program(CMAKE_OBJCOPY NAMES ${HELI_ARM_PREFIX}objcopy REQUIRED)
find_program(CMAKE_SIZE NAMES ${HELI_ARM_PREFIX}size REQUIRED)

# No host executable can run: check the compiler with a static library.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(HELI_TARGET_CPU_FLAGS "-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16")
set(CMAKE_C_FLAGS_INIT "${HELI_TARGET_CPU_FLAGS}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${HELI_TARGET_CPU_FLAGS}")

# Headers and libraries from the cross sysroot only.
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
