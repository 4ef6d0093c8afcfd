cmake_minimum_required(VERSION 3.25)
project(plumb VERSION 0.1.0 LANGUAGES C CXX)

# Target selection: "host" (Linux simulator, tests) or "board" (the STM32F4
# image; presets board and board-qemu, toolchain cmake/arm-none-eabi.cmake).
set(PLUMB_TARGET "host" CACHE STRING "host or board")
option(PLUMB_BOARD_QEMU "board: build for QEMU netduinoplus2 (SysTick sample timer)" OFF)
option(PLUMB_SANITIZE "Build with ASan and UBSan" OFF)
option(PLUMB_TESTS "Build the tests" ON)
set(PLUMB_MAX_WINDOW 4096 CACHE STRING "Largest estimator window K")

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

include(cmake/PlumbWarnings.cmake)

# --- firmware: target-independent estimators and application ---------------
set(PLUMB_ESTIMATOR_SOURCES)
foreach(src types fixed osc dline_f32 dline_q31 lsq_design lsq_f32 lsq_q31 kf_f32 kf_q31 ekf_core ekf_f32 ekf_q31 adaline_f32 adaline_q31 spsc cost)
  list(APPEND PLUMB_ESTIMATOR_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/firmware/src/${src}.c)
endforeach()
find_library(MATH_LIB m)
# plumb_estimator_library(NAME [DEFINITIONS...]): the estimators, optionally
# with the dot product forced to one implementation (for the tests).
function(plumb_estimator_library name)
  add_library(${name} STATIC ${PLUMB_ESTIMATOR_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/firmware/include)
  target_compile_definitions(${name} PUBLIC PLUMB_MAX_WINDOW=${PLUMB_MAX_WINDOW}u PRIVATE ${ARGN})
  plumb_strict(${name})
  # sqrtf as the one instruction it is (IEEE, correctly rounded on every
  # target): no errno path into the C library from the sample path (after
  # plumb_strict: its -fno-fast-math turns math-errno back on)
  target_compile_options(${name} PRIVATE -fno-math-errno)
  if(MATH_LIB)
    target_link_libraries(${name} PUBLIC ${MATH_LIB})
  endif()
endfunction()
plumb_estimator_library(plumb_estimators)

# CAN codec generated from tools/plumb.dbc (python -m plumb_tools.codegen).
add_library(plumb_can STATIC firmware/src/gen/plumb_can.c)
target_include_directories(plumb_can PUBLIC firmware/include PRIVATE firmware/include/plumb/gen)
plumb_strict(plumb_can)

add_library(plumb_app STATIC firmware/src/app.c firmware/src/params.c firmware/src/proto.c
  firmware/src/node.c)
target_include_directories(plumb_app PUBLIC hal/include)
target_link_libraries(plumb_app PUBLIC plumb_estimators plumb_can)
plumb_strict(plumb_app)
# the stored image of trained ADALINE weights (issue 10; tests/unit/test_weights.c)
target_sources(plumb_app PRIVATE firmware/src/weights.c)

if(PLUMB_TARGET STREQUAL "host")
  find_package(PkgConfig REQUIRED)
  # --- HAL, Linux target ----------------------------------------------------
  pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET libgpiod)
  add_library(plumb_hal_linux STATIC hal/linux/hal_sensor_linux.c hal/linux/hal_misc_linux.c
    hal/linux/hal_can_linux.c hal/linux/hal_gpio_linux.c)
  target_include_directories(plumb_hal_linux PUBLIC hal/include hal/linux)
  target_compile_definitions(plumb_hal_linux PRIVATE _DEFAULT_SOURCE)
  find_package(Threads REQUIRED)
  target_link_libraries(plumb_hal_linux PUBLIC Threads::Threads PkgConfig::GPIOD)
  plumb_strict(plumb_hal_linux)

  # --- host simulator -------------------------------------------------------
  # everything but main(): the executable and the tests that drive its parts
  # (tests/regression: the CSV reader, the options, the offline runner)
  add_library(plumb_hostsim_core STATIC
    host_sim/src/offline.c
    host_sim/src/adc.c
    host_sim/src/options.c
    host_sim/src/run.c
    host_sim/src/csv.c)
  target_include_directories(plumb_hostsim_core PUBLIC host_sim/src)
  target_compile_definitions(plumb_hostsim_core PRIVATE _POSIX_C_SOURCE=200809L)
  target_link_libraries(plumb_hostsim_core PUBLIC plumb_app plumb_hal_linux)
  plumb_strict(plumb_hostsim_core)
  add_executable(plumb-hostsim host_sim/src/main.c)
  target_compile_definitions(plumb-hostsim PRIVATE _POSIX_C_SOURCE=200809L)
  target_link_libraries(plumb-hostsim PRIVATE plumb_hostsim_core)
  plumb_strict(plumb-hostsim)

  if(PLUMB_TESTS)
    enable_testing()
    add_subdirectory(tests)
  endif()
endif()

if(PLUMB_TARGET STREQUAL "board")
  include(cmake/Board.cmake)
endif()
