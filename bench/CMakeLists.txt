# One Google Benchmark program per bench/*_bench.cpp.
file(GLOB _benches CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(_b ${_benches})
  get_filename_component(_n ${_b} NAME_WE)
  add_executable(${_n} ${_b})
  target_link_libraries(${_n} PRIVATE griplab_experiments benchmark::benchmark benchmark::benchmark_main)
  target_compile_definitions(${_n} PRIVATE GRIPLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  griplab_warnings(${_n})
endforeach()
