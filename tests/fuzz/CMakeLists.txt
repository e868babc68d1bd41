# Fuzz harnesses (issue 9): built with the host's warnings and, under -DHGDO_SANITIZE=ON, with
# ASan + UBSan like the unit tests. fuzz_common is the episode generator shared by harnesses:
# a firmware-adapter harness (fuzz_adapter.c) links hgdo_fuzz_common and the adapter objects,
# and converts each episode tick's SI measurement/setpoint to firmware units.
add_library(hgdo_fuzz_common STATIC fuzz_common.c)
target_include_directories(hgdo_fuzz_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
  ${CMAKE_SOURCE_DIR}/tests/c)
target_compile_options(hgdo_fuzz_common PRIVATE ${HGDO_WARNINGS} ${HGDO_FP_FLAGS}
  ${HGDO_SAN_FLAGS})
target_link_libraries(hgdo_fuzz_common PUBLIC hgdo_static)

# Quick mode in ctest: >= 1.2e6 ticks and 1e6 random parameter sets (a few seconds plain).
add_executable(fuzz_core fuzz_core.c)
target_compile_options(fuzz_core PRIVATE ${HGDO_WARNINGS} ${HGDO_FP_FLAGS} ${HGDO_SAN_FLAGS})
target_link_libraries(fuzz_core PRIVATE hgdo_fuzz_common)
add_test(NAME fuzz_core COMMAND fuzz_core)
