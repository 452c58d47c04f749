include(GoogleTest)

# One test program per layer: every tests/<layer>/*_test.cpp, linked with
# the layer's library (and what it needs). Tests find the repository's data
# through GRIPLAB_SOURCE_DIR and the shared reference data through
# GRIPLAB_SHARED_DIR when it exists.
set(GRIPLAB_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The project's shared/ folder (reference data)")

function(griplab_add_test layer)
  file(GLOB _src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*_test.cpp)
  if(NOT _src)
    return()
  endif()
  set(_name griplab_${layer}_tests)
  add_executable(${_name} ${_src})
  target_link_libraries(${_name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${_name} PRIVATE GRIPLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    GRIPLAB_SHARED_DIR="${GRIPLAB_SHARED_DIR}" GRIPLAB_BINARY_DIR="${PROJECT_BINARY_DIR}")
  griplab_warnings(${_name})
  gtest_discover_tests(${_name} WORKING_DIRECTORY ${PROJECT_BINARY_DIR} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

griplab_add_test(common griplab_common)
griplab_add_test(tire griplab_tire)
griplab_add_test(plant griplab_plant)
griplab_add_test(estimation griplab_estimation griplab_plant griplab_tire)
griplab_add_test(mu_bayes griplab_mu_bayes griplab_estimation)
griplab_add_test(controllers griplab_controllers)
griplab_add_test(experiments griplab_experiments)
add_subdirectory(slurm)
# tests/experiments/bad_input_test.cpp runs the built griplab binary.
add_dependencies(griplab_experiments_tests griplab)
