# libFuzzer harnesses (issue 11): a standalone project, not part of the
# default build. scripts/fuzz.sh configures it in build/fuzz with clang:
#
#   CC=clang CXX=clang++ cmake -S tests/fuzz -B build/fuzz -G Ninja
#   cmake --build build/fuzz
#
# It pulls in the main tree (add_subdirectory of the top-level project, tests
# off) so that the harnesses link the very libraries the firmware and the
# simulator are built from (plumb_app, plumb_hal_linux, plumb_hostsim_core)
# and follow their source lists. Everything is compiled with ASan + UBSan and
# libFuzzer's coverage instrumentation (-fsanitize=fuzzer-no-link); the
# harnesses are linked with -fsanitize=fuzzer. Any sanitizer report aborts
# (-fno-sanitize-recover=all).
cmake_minimum_required(VERSION 3.25)
project(plumb_fuzz LANGUAGES C CXX)

if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "tests/fuzz needs clang (libFuzzer): CC=clang CXX=clang++ "
                      "(scripts/setup.sh --fuzz installs it)")
endif()

set(PLUMB_FUZZ_SAN "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer")
# every object of the tree: coverage for libFuzzer, ASan, UBSan
set(CMAKE_C_FLAGS "${CMAKE_C_FLAGS} -O1 -g ${PLUMB_FUZZ_SAN} -fsanitize=fuzzer-no-link")
set(CMAKE_CXX_FLAGS "${CMAKE_CXX_FLAGS} -O1 -g ${PLUMB_FUZZ_SAN} -fsanitize=fuzzer-no-link")

# The main tree: host target, no tests, no sanitizer option of its own (the
# flags above are the fuzz build's).
set(PLUMB_TARGET "host" CACHE STRING "" FORCE)
set(PLUMB_TESTS OFF CACHE BOOL "" FORCE)
set(PLUMB_SANITIZE OFF CACHE BOOL "" FORCE)
add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../.. plumb EXCLUDE_FROM_ALL)

# The tree is -Werror for gcc (plumb_strict); clang may warn about other
# things. A warning of clang's must not fail the fuzz stage: it only reports.
foreach(lib plumb_estimators plumb_can plumb_app plumb_hal_linux plumb_hostsim_core)
  target_compile_options(${lib} PRIVATE -Wno-error -Wno-double-promotion)
endforeach()

# The estimators' numeric loops (the least-squares design above all) would
# spend most of an input in libFuzzer's comparison tracing: their edges are
# counted, their comparisons not traced (the harnesses aim at the node, the
# app, the readers: what decides, not what computes).
target_compile_options(plumb_estimators PRIVATE -fno-sanitize-coverage=trace-cmp)

# hal/drivers/slcan.c on its own (the board's SLCAN link logic).
add_library(plumb_fuzz_slcan STATIC ${CMAKE_CURRENT_SOURCE_DIR}/../../hal/drivers/slcan.c)
target_include_directories(plumb_fuzz_slcan PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/../../hal/drivers
                                                   ${CMAKE_CURRENT_SOURCE_DIR}/../../hal/include)
set_target_properties(plumb_fuzz_slcan PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)

# fuzz_<target>: tests/fuzz/fuzz_<target>.c linked with LIBS.
function(plumb_fuzzer name)
  add_executable(fuzz_${name} fuzz_${name}.c)
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN})
  target_compile_definitions(fuzz_${name} PRIVATE _GNU_SOURCE)
  target_compile_options(fuzz_${name} PRIVATE -Wall -Wextra -Werror -Wno-unused-function)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_${name} PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON)
endfunction()

plumb_fuzzer(csv plumb_hostsim_core)
plumb_fuzzer(node plumb_app plumb_hal_linux)
plumb_fuzzer(config plumb_app plumb_hal_linux)
plumb_fuzzer(slcan plumb_fuzz_slcan)
