# One regression test per defect fixed, each named after what it guards
# (README.md here). Every file is picked up by its name, nothing to list:
#   test_<what>.c   a cmocka suite, linked to the application, the Linux HAL
#                   and the host simulator's parts (plumb_hostsim_core);
#                   ctest name regression.<what>
#   test_<what>.sh  a script run as `test_<what>.sh HOSTSIM WORKDIR`
#                   (HOSTSIM: the plumb-hostsim binary); regression.<what>
#   test_<what>.py  pytest files, run with tools/tests (scripts/test.sh)
file(GLOB PLUMB_REGRESSION_C CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.c)
foreach(src ${PLUMB_REGRESSION_C})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "^test_" "" what ${name})
  add_executable(regression_${what} ${src})
  target_link_libraries(regression_${what} PRIVATE plumb_hostsim_core PkgConfig::CMOCKA)
  target_include_directories(regression_${what} PRIVATE ${CMAKE_SOURCE_DIR}/tests/unit)
  target_compile_definitions(regression_${what} PRIVATE _POSIX_C_SOURCE=200809L
    PLUMB_VECTORS_DIR="${PLUMB_VECTORS_DIR}")
  plumb_strict(regression_${what})
  target_compile_options(regression_${what} PRIVATE -Wno-double-promotion)
  add_test(NAME regression.${what} COMMAND regression_${what})
endforeach()

file(GLOB PLUMB_REGRESSION_SH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.sh)
foreach(src ${PLUMB_REGRESSION_SH})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "^test_" "" what ${name})
  add_test(NAME regression.${what}
    COMMAND ${src} $<TARGET_FILE:plumb-hostsim> ${CMAKE_CURRENT_BINARY_DIR}/work-${what})
endforeach()
