find_package(PkgConfig REQUIRED)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

set(PLUMB_VECTORS_DIR ${CMAKE_CURRENT_SOURCE_DIR}/vectors)

# One cmocka suite per firmware module.
foreach(mod types fixed osc dline lsq kf ekf adaline spsc app node)
  add_executable(test_${mod} unit/test_${mod}.c)
  target_link_libraries(test_${mod} PRIVATE plumb_app plumb_hal_linux PkgConfig::CMOCKA)
  target_compile_definitions(test_${mod} PRIVATE
    PLUMB_VECTORS_DIR="${PLUMB_VECTORS_DIR}" _POSIX_C_SOURCE=200809L)
  plumb_strict(test_${mod})
  target_compile_options(test_${mod} PRIVATE -Wno-double-promotion)
  add_test(NAME unit.${mod} COMMAND test_${mod})
endforeach()

# The stored weights image (firmware/src/weights.c, in plumb_app).
add_executable(test_weights unit/test_weights.c)
target_link_libraries(test_weights PRIVATE plumb_app PkgConfig::CMOCKA)
plumb_strict(test_weights)
target_compile_definitions(test_weights PRIVATE PLUMB_VECTORS_DIR="${PLUMB_VECTORS_DIR}")
target_compile_options(test_weights PRIVATE -Wno-double-promotion)
add_test(NAME unit.weights COMMAND test_weights)

# The Linux target's weights file (hal_weights_*, hal/linux/hal_misc_linux.c).
add_executable(test_hal_weights_linux unit/test_hal_weights_linux.c)
target_link_libraries(test_hal_weights_linux PRIVATE plumb_hal_linux PkgConfig::CMOCKA)
target_compile_definitions(test_hal_weights_linux PRIVATE _DEFAULT_SOURCE)
plumb_strict(test_hal_weights_linux)
add_test(NAME unit.hal_weights_linux COMMAND test_hal_weights_linux)

# The ISR cost model: the estimators library only (no application, no HAL).
add_executable(test_cost unit/test_cost.c)
target_link_libraries(test_cost PRIVATE plumb_estimators PkgConfig::CMOCKA)
plumb_strict(test_cost)
target_compile_options(test_cost PRIVATE -Wno-double-promotion)
add_test(NAME unit.cost COMMAND test_cost)

# The host side of the bench image's NLMS kernel check (tests/board/nlms_check.h).
add_executable(plumb-nlms-check board/nlms_check_host.c)
target_include_directories(plumb-nlms-check PRIVATE board)
target_link_libraries(plumb-nlms-check PRIVATE plumb_estimators)
plumb_strict(plumb-nlms-check)

# The generated CAN codec against cantools' vectors.
add_executable(test_proto unit/test_proto.c)
target_include_directories(test_proto PRIVATE unit)
target_link_libraries(test_proto PRIVATE plumb_can PkgConfig::CMOCKA)
target_compile_definitions(test_proto PRIVATE PLUMB_VECTORS_DIR="${PLUMB_VECTORS_DIR}"
  _POSIX_C_SOURCE=200809L)
plumb_strict(test_proto)
add_test(NAME unit.proto COMMAND test_proto)

# float64 Eigen references held against the C float32 estimators.
foreach(ref lsq kf ekf nlms)
  add_executable(ref_${ref} ref/ref_${ref}.cpp)
  target_link_libraries(ref_${ref} PRIVATE plumb_estimators Eigen3::Eigen PkgConfig::CMOCKA)
  plumb_strict(ref_${ref})
  target_compile_options(ref_${ref} PRIVATE -Wno-double-promotion)
  add_test(NAME ref.${ref} COMMAND ref_${ref})
endforeach()

# The dot product's other implementations, which this CPU may not select:
# the board's portable loop and the x86 vector loop without FMA.
plumb_estimator_library(plumb_estimators_portable PLUMB_DOT3_PORTABLE)
plumb_estimator_library(plumb_estimators_nofma PLUMB_DOT3_NO_FMA)
foreach(variant portable nofma)
  foreach(t dline lsq)
    add_executable(test_${t}_${variant} unit/test_${t}.c)
    target_link_libraries(test_${t}_${variant} PRIVATE plumb_estimators_${variant} PkgConfig::CMOCKA)
    target_compile_definitions(test_${t}_${variant} PRIVATE PLUMB_VECTORS_DIR="${PLUMB_VECTORS_DIR}")
    plumb_strict(test_${t}_${variant})
    target_compile_options(test_${t}_${variant} PRIVATE -Wno-double-promotion)
    add_test(NAME unit.${t}.${variant} COMMAND test_${t}_${variant})
  endforeach()
  add_executable(ref_lsq_${variant} ref/ref_lsq.cpp)
  target_link_libraries(ref_lsq_${variant} PRIVATE plumb_estimators_${variant} Eigen3::Eigen PkgConfig::CMOCKA)
  plumb_strict(ref_lsq_${variant})
  target_compile_options(ref_lsq_${variant} PRIVATE -Wno-double-promotion)
  add_test(NAME ref.lsq.${variant} COMMAND ref_lsq_${variant})
endforeach()

# The offline runner's command-line contract.
add_test(NAME hostsim.cli
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/hostsim/test_cli.sh $<TARGET_FILE:plumb-hostsim>
          ${CMAKE_CURRENT_BINARY_DIR}/cli-work)

# The numerical floor at full scale (plumb-floor --help); the test runs a
# shorter input, the documented figures come from the default 1e6 samples.
add_executable(plumb-floor bench/floor.cpp)
target_link_libraries(plumb-floor PRIVATE plumb_estimators Eigen3::Eigen)
plumb_strict(plumb-floor)
target_compile_options(plumb-floor PRIVATE -Wno-double-promotion)
add_test(NAME bench.floor COMMAND plumb-floor --samples 50000)

# One regression test per defect fixed (tests/regression/README.md).
add_subdirectory(regression)

# Device models and host-tested driver logic (tests/devices/).
add_subdirectory(devices)

# The QEMU real-time plugin (tools/tests/test_board_realtime.py).
add_subdirectory(qemu)
