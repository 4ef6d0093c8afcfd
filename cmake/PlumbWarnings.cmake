# Warnings as errors, reproducible floating point, optional sanitizers.
function(plumb_strict tgt)
  target_compile_options(${tgt} PRIVATE
    -Wall -Wextra -Werror -Wshadow -Wdouble-promotion -Wformat=2
    $<$<COMPILE_LANGUAGE:C>:-Wstrict-prototypes -Wmissing-prototypes>
    # No FMA contraction and no value-changing math: the float32 results are
    # then the same on the host and on the Cortex-M4F.
    -ffp-contract=off -fno-fast-math)
  if(PLUMB_SANITIZE)
    target_compile_options(${tgt} PRIVATE -fsanitize=address,undefined
      -fno-sanitize-recover=all -fno-omit-frame-pointer)
    target_link_options(${tgt} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()
