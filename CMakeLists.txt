# hgdo: float32 HGDO + SMC + mixer core for the Crazyflie 2.1.
#
# Host build (default): shared + static library, C unit tests (ctest), optional sanitizers.
# Cortex-M4 build: configure with -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake; builds the
# core objects with the firmware's flags and a check that no double-precision helper is used.
cmake_minimum_required(VERSION 3.20)
project(hgdo VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CROSSCOMPILING)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(HGDO_SANITIZE "Build the host library and tests with AddressSanitizer + UBSan" OFF)

set(HGDO_CORE_SOURCES
  csrc/hgdo_controller.c
  csrc/hgdo_observer.c
  csrc/hgdo_smc.c
  csrc/hgdo_mixer.c)

# Warnings are errors; -ffp-contract=off on host and target so a*b+c rounds the same way on
# both (the target would otherwise fuse it into a VFMA).
set(HGDO_WARNINGS -Wall -Wextra -Werror -Wdouble-promotion -Wfloat-conversion -Wshadow
  -Wstrict-prototypes -Wmissing-prototypes -Wundef)
set(HGDO_FP_FLAGS -ffp-contract=off -fno-math-errno)

if(CMAKE_CROSSCOMPILING)
  # ---- Cortex-M4 (STM32F405) with the firmware's flags (CRAZYFLIE.md, "Build flags") ----
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_library(hgdo_m4 STATIC ${HGDO_CORE_SOURCES})
  target_include_directories(hgdo_m4 PUBLIC csrc)
  target_compile_options(hgdo_m4 PRIVATE ${HGDO_M4_FLAGS} ${HGDO_WARNINGS} ${HGDO_FP_FLAGS}
    -fno-strict-aliasing -fstack-usage -ffunction-sections -fdata-sections)
  target_compile_definitions(hgdo_m4 PRIVATE CRAZYFLIE_FW)
  set_target_properties(hgdo_m4 PROPERTIES C_STANDARD 11 C_EXTENSIONS ON) # -std=gnu11
  add_custom_target(check_m4 ALL
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/tools/check_target_object.py
            --nm ${CMAKE_NM} --size ${HGDO_SIZE_TOOL} --stack-dir ${CMAKE_BINARY_DIR}
            $<TARGET_FILE:hgdo_m4>
    DEPENDS hgdo_m4
    COMMENT "Checking the Cortex-M4 core for double-precision helpers"
    VERBATIM)
  # The firmware adapter against the project's declarations of the firmware types (the real
  # firmware build is documented in firmware_patch/README.md). It keeps static state by design.
  add_library(hgdo_adapter_m4 STATIC firmware_patch/src/hgdo_adapter.c)
  target_include_directories(hgdo_adapter_m4 PRIVATE csrc firmware_patch/src
    firmware_patch/host/include firmware_patch/host/target_stubs)
  target_compile_options(hgdo_adapter_m4 PRIVATE ${HGDO_M4_FLAGS} ${HGDO_WARNINGS}
    ${HGDO_FP_FLAGS} -fno-strict-aliasing -fstack-usage -ffunction-sections -fdata-sections)
  target_compile_definitions(hgdo_adapter_m4 PRIVATE CRAZYFLIE_FW)
  set_target_properties(hgdo_adapter_m4 PROPERTIES C_STANDARD 11 C_EXTENSIONS ON)
  add_custom_target(check_adapter_m4 ALL
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/tools/check_target_object.py
            --nm ${CMAKE_NM} --size ${HGDO_SIZE_TOOL} --allow-data
            $<TARGET_FILE:hgdo_adapter_m4>
    DEPENDS hgdo_adapter_m4
    COMMENT "Checking the Cortex-M4 firmware adapter for double-precision helpers"
    VERBATIM)
  # Bare-metal image for the instruction-count benchmark (tools/emu/README.md): the very
  # hgdo_m4 objects above, linked with newlib-nano's libc and libm, run in an emulator.
  enable_language(ASM)
  add_executable(hgdo_emu.elf tools/emu/startup.S tools/emu/harness.c tools/emu/emu_stack.c)
  target_compile_options(hgdo_emu.elf PRIVATE ${HGDO_M4_FLAGS} ${HGDO_WARNINGS}
    ${HGDO_FP_FLAGS} -fno-strict-aliasing -ffunction-sections -fdata-sections)
  set_target_properties(hgdo_emu.elf PROPERTIES C_STANDARD 11 C_EXTENSIONS ON)
  target_link_libraries(hgdo_emu.elf PRIVATE hgdo_m4 m)
  target_link_options(hgdo_emu.elf PRIVATE ${HGDO_M4_FLAGS} -nostartfiles
    -T${CMAKE_SOURCE_DIR}/tools/emu/link.ld -Wl,--gc-sections
    -Wl,-Map=${CMAKE_BINARY_DIR}/hgdo_emu.map)
  set_target_properties(hgdo_emu.elf PROPERTIES LINK_DEPENDS
    ${CMAKE_SOURCE_DIR}/tools/emu/link.ld)
  # hgdo as flown: controllerOutOfTree (the adapter above + the core) called per tick as
  # stabilizer.c calls it, on the project's firmware-type mirrors compiled for the target (the
  # vehicle's ARM layout, 1-byte enums; harness_controller.c asserts it).
  add_executable(hgdo_emu_flown.elf tools/emu/startup.S tools/emu/harness_controller.c
    tools/emu/emu_stack.c tools/emu/firmware_stubs.c)
  target_include_directories(hgdo_emu_flown.elf PRIVATE csrc firmware_patch/src
    firmware_patch/host/include)
  target_compile_options(hgdo_emu_flown.elf PRIVATE ${HGDO_M4_FLAGS} ${HGDO_WARNINGS}
    ${HGDO_FP_FLAGS} -fno-strict-aliasing -ffunction-sections -fdata-sections)
  target_compile_definitions(hgdo_emu_flown.elf PRIVATE CRAZYFLIE_FW EMU_HGDO_ADAPTER
    EMU_CONTROLLER_INIT=controllerOutOfTreeInit EMU_CONTROLLER_TEST=controllerOutOfTreeTest
    EMU_CONTROLLER_STEP=controllerOutOfTree)
  set_target_properties(hgdo_emu_flown.elf PROPERTIES C_STANDARD 11 C_EXTENSIONS ON)
  target_link_libraries(hgdo_emu_flown.elf PRIVATE hgdo_adapter_m4 hgdo_m4 m)
  target_link_options(hgdo_emu_flown.elf PRIVATE ${HGDO_M4_FLAGS} -nostartfiles
    -T${CMAKE_SOURCE_DIR}/tools/emu/link.ld -Wl,--gc-sections
    -Wl,-Map=${CMAKE_BINARY_DIR}/hgdo_emu_flown.map)
  set_target_properties(hgdo_emu_flown.elf PROPERTIES LINK_DEPENDS
    ${CMAKE_SOURCE_DIR}/tools/emu/link.ld)
  return()
endif()

# ---- host ----
if(HGDO_SANITIZE)
  set(HGDO_SAN_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all
    -fno-omit-frame-pointer)
else()
  set(HGDO_SAN_FLAGS)
endif()

add_library(hgdo_objects OBJECT ${HGDO_CORE_SOURCES})
target_include_directories(hgdo_objects PUBLIC csrc)
target_compile_options(hgdo_objects PRIVATE ${HGDO_WARNINGS} ${HGDO_FP_FLAGS} ${HGDO_SAN_FLAGS})
set_target_properties(hgdo_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(hgdo SHARED $<TARGET_OBJECTS:hgdo_objects>)
add_library(hgdo_static STATIC $<TARGET_OBJECTS:hgdo_objects>)
foreach(lib hgdo hgdo_static)
  target_include_directories(${lib} PUBLIC csrc)
  target_link_libraries(${lib} PUBLIC m)
  target_link_options(${lib} PUBLIC ${HGDO_SAN_FLAGS})
endforeach()

# The firmware adapter on the host declarations, with every warning as an error (the Python
# extension that runs it compiles it with fewer checks).
add_library(hgdo_adapter_host OBJECT firmware_patch/src/hgdo_adapter.c
  firmware_patch/host/hgdo_host_clock.c)
target_include_directories(hgdo_adapter_host PRIVATE csrc firmware_patch/src
  firmware_patch/host/include)
target_compile_options(hgdo_adapter_host PRIVATE ${HGDO_WARNINGS} ${HGDO_FP_FLAGS}
  ${HGDO_SAN_FLAGS})

enable_testing()
file(GLOB HGDO_C_TESTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/c/test_*.c)
foreach(test_src ${HGDO_C_TESTS})
  get_filename_component(test_name ${test_src} NAME_WE)
  add_executable(${test_name} ${test_src})
  target_compile_options(${test_name} PRIVATE ${HGDO_WARNINGS} ${HGDO_FP_FLAGS} ${HGDO_SAN_FLAGS})
  target_link_libraries(${test_name} PRIVATE hgdo_static)
  add_test(NAME ${test_name} COMMAND ${test_name})
endforeach()
# test_fastmath sweeps every float32 of hgdo_sincosf's domain on two threads (about 20 s on
# 2 free cores). Under the sanitizers it sweeps [0.5, 128] rad only (every reduced argument;
# the plain build covers the rest): instrumented, the subnormal range would take minutes.
find_package(Threads REQUIRED)
target_link_libraries(test_fastmath PRIVATE Threads::Threads)
if(HGDO_SANITIZE)
  set_tests_properties(test_fastmath PROPERTIES DISABLED TRUE)
  add_test(NAME test_fastmath_reduced COMMAND test_fastmath 3f000000 43000000)
endif()

# Fuzz harnesses (tests/fuzz/README in its CMakeLists.txt), run by ctest in a quick mode.
add_subdirectory(tests/fuzz)

# Host microbenchmarks (print figures; not tests): the core compiled at -O2 (bench_step) and
# at the firmware's -Os (bench_step_os), each with its own copy of the core objects.
foreach(variant O2 Os)
  if(variant STREQUAL "O2")
    set(bench_name bench_step)
    set(bench_opt -O2)
  else()
    set(bench_name bench_step_os)
    set(bench_opt -Os)
  endif()
  set(bench_core_flags ${bench_opt} -std=gnu11 -fno-strict-aliasing ${HGDO_FP_FLAGS})
  add_library(hgdo_bench_core_${variant} STATIC ${HGDO_CORE_SOURCES})
  target_include_directories(hgdo_bench_core_${variant} PUBLIC csrc)
  target_compile_options(hgdo_bench_core_${variant} PRIVATE ${HGDO_WARNINGS} ${bench_core_flags})
  target_link_libraries(hgdo_bench_core_${variant} PUBLIC m)
  add_executable(${bench_name} bench/bench_step.c)
  target_compile_options(${bench_name} PRIVATE ${HGDO_WARNINGS} ${HGDO_FP_FLAGS} -O2)
  string(REPLACE ";" " " bench_flags_text "${bench_core_flags}")
  target_compile_definitions(${bench_name} PRIVATE
    HGDO_BENCH_INPUTS="${CMAKE_SOURCE_DIR}/bench/flight_inputs.bin"
    HGDO_BENCH_OPT="${bench_opt}" HGDO_BENCH_FLAGS="${bench_flags_text}")
  target_link_libraries(${bench_name} PRIVATE hgdo_bench_core_${variant})
endforeach()
