# Warnings as errors, reproducible floating point, optional sanitizers.
function(plumb_strict tgt)
  target_compile_options(${tgt} PRIVATE
    -Wall -Wextra -Werror -Wshadow -Wdouble-promotion -Wformat=2
    $<$<COMPILE_LANGUAGE:C>:-Wstrict-prototypes -Wmissing-prototypes>
    # No FMA contraction and no value-changing math: the float32 results are
    # then the same on the host and on the Cortex-M4F.
    -ffp-contract=off -fno-fast-math)
  # Implicit conversions that may change a value are errors too (issue 11):
  # -Wconversion (narrowing, float to integer, double to float) and
  # -Wsign-conversion; where a conversion is meant, a cast says so. C only
  # (the C++ targets are the Eigen references), for every target but the
  # suites under tests/ (tests/devices adds both flags to its own; the rest
  # have not been made clean yet).
  get_target_property(_plumb_dir ${tgt} SOURCE_DIR)
  string(FIND "${_plumb_dir}/" "${PROJECT_SOURCE_DIR}/tests/" _plumb_in_tests)
  if(NOT _plumb_in_tests EQUAL 0)
    target_compile_options(${tgt} PRIVATE
      $<$<COMPILE_LANGUAGE:C>:-Wconversion> $<$<COMPILE_LANGUAGE:C>:-Wsign-conversion>)
  endif()
  if(PLUMB_SANITIZE)
    target_compile_options(${tgt} PRIVATE -fsanitize=address,undefined
      -fno-sanitize-recover=all -fno-omit-frame-pointer)
    target_link_options(${tgt} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()
