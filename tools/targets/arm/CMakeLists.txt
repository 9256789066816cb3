# Firmware for one generated controller on QEMU's mps2-an386 (Cortex-M4F), built from
# the controller's own kit (its CMakeLists.txt, through add_subdirectory) with the
# toolchain file arm-none-eabi-cortex-m4f.cmake. tools/targets.py configures it with
#
#   -DFLATCTL_KIT=<folder written by flatctl.generate_c>  -DFLATCTL_NAME=<C name>
#   -DFLATCTL_KEEP=<entry point;entry point;...>
#
# and builds three images:
#   baseline.elf  start-up + an empty self-test: what every image carries
#   law.elf       baseline + the controller's entry points (kept with --undefined), no
#                 test vectors: the controller's own flash and RAM, libm pieces included
#   selftest.elf  start-up + NAME_selftest() and the controller: run under QEMU
cmake_minimum_required(VERSION 3.13)
project(flatctl_target_arm LANGUAGES C)

set(FLATCTL_KIT "" CACHE PATH "folder of the generated controller and its kit")
set(FLATCTL_NAME "" CACHE STRING "C name of the controller (generate_c's name)")
set(FLATCTL_KEEP "" CACHE STRING "entry points the law-only image keeps")
if(NOT FLATCTL_KIT OR NOT FLATCTL_NAME)
  message(FATAL_ERROR "set FLATCTL_KIT and FLATCTL_NAME")
endif()

# The controller's kit, unchanged: targets ${FLATCTL_NAME} and ${FLATCTL_NAME}_test.
add_subdirectory("${FLATCTL_KIT}" kit)

set(LINKER_SCRIPT "${CMAKE_CURRENT_SOURCE_DIR}/mps2-an386.ld")
# The empty self-test, shared with the AVR harness; copied so that its object file's
# path stays inside this build tree.
configure_file("${CMAKE_CURRENT_SOURCE_DIR}/../stub.c" "${CMAKE_CURRENT_BINARY_DIR}/stub.c"
               COPYONLY)
set(STUB "${CMAKE_CURRENT_BINARY_DIR}/stub.c")

# One image: startup.c calling SELFTEST, linked with the given libraries.
function(flatctl_image image selftest)
  add_executable(${image} "${CMAKE_CURRENT_SOURCE_DIR}/startup.c" ${ARGN})
  set_target_properties(${image} PROPERTIES
    SUFFIX ".elf"
    C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
    LINK_DEPENDS "${LINKER_SCRIPT}")
  target_compile_definitions(${image} PRIVATE
    TARGET_SELFTEST=${selftest} "TARGET_LABEL=\"${FLATCTL_NAME}\"")
  target_link_options(${image} PRIVATE
    "-T${LINKER_SCRIPT}" "-Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/${image}.map")
endfunction()

flatctl_image(baseline flatctl_stub_selftest "${STUB}")

flatctl_image(law flatctl_stub_selftest "${STUB}")
target_link_libraries(law PRIVATE ${FLATCTL_NAME})
foreach(symbol IN LISTS FLATCTL_KEEP)
  target_link_options(law PRIVATE "-Wl,--undefined=${symbol}")
endforeach()

flatctl_image(selftest ${FLATCTL_NAME}_selftest)
target_link_libraries(selftest PRIVATE ${FLATCTL_NAME}_test)
