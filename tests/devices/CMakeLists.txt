# Device models and host-testable driver logic (hal/drivers/): one .cmake per module.

# plumb_conv_library(NAME SOURCE [INCLUDE_DIRS...]): a static library of one
# driver or model source, -Wconversion -Wsign-conversion clean on top of
# plumb_strict, with its own folder and hal/include public.
function(plumb_conv_library name source)
  get_filename_component(dir ${source} DIRECTORY)
  add_library(${name} STATIC ${source})
  target_include_directories(${name} PUBLIC ${dir} ${PROJECT_SOURCE_DIR}/hal/include ${ARGN})
  plumb_strict(${name})
  target_compile_options(${name} PRIVATE -Wconversion -Wsign-conversion)
endfunction()

# plumb_device_test(NAME LIBS...): tests/unit/test_NAME.c linked with LIBS
# and cmocka, registered as unit.NAME.
function(plumb_device_test name)
  add_executable(test_${name} ${PROJECT_SOURCE_DIR}/tests/unit/test_${name}.c)
  target_link_libraries(test_${name} PRIVATE ${ARGN} PkgConfig::CMOCKA)
  plumb_strict(test_${name})
  add_test(NAME unit.${name} COMMAND test_${name})
endfunction()

include(${CMAKE_CURRENT_SOURCE_DIR}/resetlog.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/store.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/ads131m02.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/slcan.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/sampler.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/bxcan.cmake)
