# hal/stm32f4/can_bxcan.c: the board's CAN driver itself, built for the host
# with -DPLUMB_REGS_MODEL (regs.h sends its register access to the model),
# against the bxCAN behavioural model (tests/devices/bxcan_model.c).
plumb_conv_library(plumb_bxcan_model ${CMAKE_CURRENT_SOURCE_DIR}/bxcan_model.c)
add_library(plumb_bxcan_host STATIC ${PROJECT_SOURCE_DIR}/hal/stm32f4/can_bxcan.c)
target_include_directories(plumb_bxcan_host PUBLIC ${PROJECT_SOURCE_DIR}/hal/stm32f4
  ${PROJECT_SOURCE_DIR}/hal/include ${PROJECT_SOURCE_DIR}/hal/drivers ${PROJECT_SOURCE_DIR}/firmware/include)
target_compile_definitions(plumb_bxcan_host PUBLIC PLUMB_REGS_MODEL)
plumb_strict(plumb_bxcan_host)
target_compile_options(plumb_bxcan_host PRIVATE -Wconversion -Wsign-conversion)
plumb_device_test(bxcan plumb_bxcan_host plumb_bxcan_model)
target_include_directories(test_bxcan PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
