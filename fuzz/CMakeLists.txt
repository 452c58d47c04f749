# libFuzzer targets (clang only; README, "Robustness: bad input, fuzzing, sanitizers": how to run them).
# Configure a build of its own with the sanitizers and coverage on every
# object, for example (the Makefile's `fuzz` target does this):
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DGRIPLAB_BUILD_FUZZ=ON \
#     -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=undefined"
# Each target links libFuzzer's main (-fsanitize=fuzzer).
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "GRIPLAB_BUILD_FUZZ needs clang (libFuzzer): CXX=clang++")
endif()

function(griplab_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE GRIPLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  griplab_warnings(${name})
endfunction()

griplab_add_fuzzer(tir_fuzz griplab_tire)
griplab_add_fuzzer(json_fuzz griplab_experiments)
griplab_add_fuzzer(log_fuzz griplab_experiments)
