# The STM32F405/407 image: plumb.elf, .bin, .hex, a map file and a size
# report that fails the build over budget; flash targets for OpenOCD
# (ST-Link) and st-flash. Options (cache variables, -D...):
set(PLUMB_HSE_HZ 8000000 CACHE STRING "board: HSE crystal, Hz (multiple of 1 MHz)")
set(PLUMB_ADC_OSR 4096 CACHE STRING "board: ADC oversampling ratio (sample rate = 8 MHz / (2 OSR): 4096 -> 976.5625 Hz, 1024 -> 3906.25 Hz)")
set(PLUMB_CAN_BITRATE 500000 CACHE STRING "board: CAN bit rate, 500000 or 1000000")
set(PLUMB_BOARD_NODE 0 CACHE STRING "board: CAN node number 0..15")
set(PLUMB_FLASH_BUDGET 262144 CACHE STRING "board: largest flash use, bytes")
# The QEMU image keeps its emulated flash sectors (config and weights) and
# what the board puts in CCM (netduinoplus2 has none) in SRAM: 16 KiB more.
if(PLUMB_BOARD_QEMU)
  set(_plumb_ram_default 114688)
else()
  set(_plumb_ram_default 98304)
endif()
set(PLUMB_RAM_BUDGET ${_plumb_ram_default} CACHE STRING "board: largest SRAM use (data+bss+noinit+stack), bytes")
set(PLUMB_CCM_BUDGET 65536 CACHE STRING "board: largest CCM use, bytes")
if(NOT PLUMB_CAN_BITRATE MATCHES "^(500000|1000000)$")
  message(FATAL_ERROR "PLUMB_CAN_BITRATE must be 500000 or 1000000")
endif()

set(BOARD_DIR ${PROJECT_SOURCE_DIR}/hal/stm32f4)
add_executable(plumb.elf
  ${BOARD_DIR}/startup.c ${BOARD_DIR}/clock.c ${BOARD_DIR}/uart.c ${BOARD_DIR}/slcan.c
  ${BOARD_DIR}/can_bxcan.c ${BOARD_DIR}/adc_spi.c ${BOARD_DIR}/hal_board.c
  ${BOARD_DIR}/fault.c ${PROJECT_SOURCE_DIR}/firmware/board/main.c)
target_include_directories(plumb.elf PRIVATE ${BOARD_DIR})
# reset record and watchdog policy (host-tested: tests/devices/resetlog.cmake)
target_sources(plumb.elf PRIVATE ${PROJECT_SOURCE_DIR}/hal/drivers/resetlog.c)
target_include_directories(plumb.elf PRIVATE ${PROJECT_SOURCE_DIR}/hal/drivers)
# ADS131M02 driver logic (host-tested: tests/devices/ads131m02.cmake)
target_sources(plumb.elf PRIVATE ${PROJECT_SOURCE_DIR}/hal/drivers/ads131m02.c)
# sample-source bookkeeping: supervision, lock-step ring (host-tested: tests/devices/sampler.cmake)
target_sources(plumb.elf PRIVATE ${PROJECT_SOURCE_DIR}/hal/drivers/sampler.c)
# SLCAN link: codec, admission by bandwidth, rings (host-tested: tests/devices/slcan.cmake)
set(PLUMB_SLCAN_BAUD 115200 CACHE STRING "board: SLCAN link (USART1) baud rate, 8N1")
target_sources(plumb.elf PRIVATE ${PROJECT_SOURCE_DIR}/hal/drivers/slcan.c)
set_source_files_properties(${BOARD_DIR}/uart.c PROPERTIES
  COMPILE_DEFINITIONS PLUMB_SLCAN_BAUD=${PLUMB_SLCAN_BAUD}u)
# configuration store, flash sectors 1-2 (host-tested: tests/devices/store.cmake);
# the QEMU image runs the same store over the flash model on a RAM array
target_sources(plumb.elf PRIVATE ${BOARD_DIR}/flash.c ${PROJECT_SOURCE_DIR}/hal/drivers/store.c
  $<$<BOOL:${PLUMB_BOARD_QEMU}>:${PROJECT_SOURCE_DIR}/tests/devices/flash_model.c>)
target_include_directories(plumb.elf PRIVATE
  $<$<BOOL:${PLUMB_BOARD_QEMU}>:${PROJECT_SOURCE_DIR}/tests/devices>)
target_compile_definitions(plumb.elf PRIVATE
  PLUMB_HSE_HZ=${PLUMB_HSE_HZ}u PLUMB_ADC_OSR=${PLUMB_ADC_OSR}u
  PLUMB_CAN_BITRATE=${PLUMB_CAN_BITRATE}u PLUMB_BOARD_NODE=${PLUMB_BOARD_NODE}u
  $<$<BOOL:${PLUMB_BOARD_QEMU}>:PLUMB_BOARD_QEMU>)
target_link_libraries(plumb_estimators PUBLIC m)
# the node's weights in transit (12 K bytes, main loop only) in the CCM
# beside the weights store's copy buffer: no SRAM (QEMU: no CCM, SRAM)
if(NOT PLUMB_BOARD_QEMU)
  target_compile_definitions(plumb_app PRIVATE PLUMB_NODE_WEIGHTS_IN_CCM)
endif()
target_link_libraries(plumb.elf PRIVATE plumb_app m)
plumb_strict(plumb.elf)
target_link_options(plumb.elf PRIVATE -T${BOARD_DIR}/stm32f405.ld
  -Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/plumb.map -Wl,--print-memory-usage)
set_target_properties(plumb.elf PROPERTIES LINK_DEPENDS ${BOARD_DIR}/stm32f405.ld)
add_custom_command(TARGET plumb.elf POST_BUILD
  COMMAND ${CMAKE_OBJCOPY} -O binary plumb.elf plumb.bin
  COMMAND ${CMAKE_OBJCOPY} -O ihex plumb.elf plumb.hex
  COMMAND ${CMAKE_COMMAND} -DSIZE=${CMAKE_SIZE} -DELF=plumb.elf
          -DFLASH_BUDGET=${PLUMB_FLASH_BUDGET} -DRAM_BUDGET=${PLUMB_RAM_BUDGET}
          -DCCM_BUDGET=${PLUMB_CCM_BUDGET} -P ${PROJECT_SOURCE_DIR}/cmake/SizeReport.cmake
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  BYPRODUCTS plumb.bin plumb.hex plumb.map
  VERBATIM)
# The sample path must run from RAM while the flash is erased: fail the
# build when anything it reaches lies in flash (tests/board/check_ram_path.py).
option(PLUMB_CHECK_RAM_PATH "board: check that the sample path is RAM-resident" ON)
if(PLUMB_CHECK_RAM_PATH)
  find_package(Python3 COMPONENTS Interpreter REQUIRED)
  add_custom_command(TARGET plumb.elf POST_BUILD
    COMMAND Python3::Interpreter ${PROJECT_SOURCE_DIR}/tests/board/check_ram_path.py plumb.elf
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} VERBATIM)
endif()

# flash: ST-Link on SWD (see README "Flashing the board")
add_custom_target(flash-openocd
  COMMAND openocd -f interface/stlink.cfg -f target/stm32f4x.cfg
          -c "program plumb.elf verify reset exit"
  DEPENDS plumb.elf WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} USES_TERMINAL VERBATIM)
add_custom_target(flash-stflash
  COMMAND st-flash --reset write plumb.bin 0x08000000
  DEPENDS plumb.elf WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} USES_TERMINAL VERBATIM)

# The ISR worst-case benchmark (QEMU build only: tools/plumb_tools/isr_bench.py).
# Its own start-up and console (tests/board/isr_bench_start.c): the board
# build's estimator library and the cost model, none of the drivers. The
# whole-ISR hook (tests/board/isr_bench.h) adds plumb_app when it is used.
if(PLUMB_BOARD_QEMU)
  add_executable(plumb-isr-bench.elf
    ${PROJECT_SOURCE_DIR}/tests/board/isr_bench_start.c
    ${PROJECT_SOURCE_DIR}/tests/board/isr_bench_main.c)
  target_include_directories(plumb-isr-bench.elf PRIVATE ${BOARD_DIR} ${PROJECT_SOURCE_DIR}/tests/board)
  target_link_libraries(plumb-isr-bench.elf PRIVATE plumb_estimators m)
  plumb_strict(plumb-isr-bench.elf)
  target_compile_options(plumb-isr-bench.elf PRIVATE -Wno-double-promotion)
  target_link_options(plumb-isr-bench.elf PRIVATE -T${BOARD_DIR}/stm32f405.ld)
  # The whole-ISR rows: a file defining isr_bench_app_rows() (isr_bench.h)
  if(EXISTS ${PROJECT_SOURCE_DIR}/tests/board/isr_bench_app.c)
    target_sources(plumb-isr-bench.elf PRIVATE ${PROJECT_SOURCE_DIR}/tests/board/isr_bench_app.c)
    target_link_libraries(plumb-isr-bench.elf PRIVATE plumb_app)
  endif()
endif()
