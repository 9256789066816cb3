# CMake toolchain file: bare-metal Cortex-M4F (FPv4-SP, hard-float ABI) with the Arm GNU
# toolchain (arm-none-eabi-gcc) and newlib-nano, as used by tools/targets.py.
#
#   cmake -DCMAKE_TOOLCHAIN_FILE=tools/targets/arm/arm-none-eabi-cortex-m4f.cmake ...
#
# The compiler is looked up on PATH. Every warning is an error. -ffunction-sections,
# -fdata-sections and --gc-sections let the linker drop what the image does not use,
# as any firmware build does, so that the sizes reported are those a product would ship.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

find_program(FLATCTL_ARM_GCC arm-none-eabi-gcc REQUIRED)
set(CMAKE_C_COMPILER "${FLATCTL_ARM_GCC}")
# A bare-metal compiler cannot link a test program without a start-up file: check it by
# building a static library instead.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(FLATCTL_ARM_CPU_FLAGS "-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16")
set(FLATCTL_ARM_WARN_FLAGS "-Wall -Wextra -Werror")
set(CMAKE_C_FLAGS_INIT
    "${FLATCTL_ARM_CPU_FLAGS} -O2 --specs=nano.specs ${FLATCTL_ARM_WARN_FLAGS} -ffunction-sections -fdata-sections")
# CMake passes the C flags to the link too, so --specs=nano.specs (which may be given only
# once) sits in CMAKE_C_FLAGS_INIT alone.
set(CMAKE_EXE_LINKER_FLAGS_INIT "-nostartfiles -Wl,--gc-sections -Wl,--fatal-warnings")

# Only the cross toolchain's own headers and libraries.
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
