cmake_minimum_required(VERSION 3.20)
project(griplab VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRIPLAB_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GRIPLAB_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(GRIPLAB_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (clang)" OFF)

include(GNUInstallDirs)

# All dependencies come from Debian packages, found the standard way.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
find_package(Threads REQUIRED)
find_package(CLI11 CONFIG REQUIRED)

# Warnings on, per target (no global flags).
function(griplab_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
endfunction()

# A layer library: every .cpp in its folder; headers included as "layer/x.hpp".
# griplab_add_layer(name dir [PUBLIC deps...] [PRIVATE deps...]): the link
# visibility states the layering (DESIGN.md).
function(griplab_add_layer name dir)
  cmake_parse_arguments(L "" "" "PUBLIC;PRIVATE" ${ARGN})
  file(GLOB _src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  if(_src)
    add_library(${name} ${_src})
    target_include_directories(${name} PUBLIC
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/griplab>)
    target_link_libraries(${name} PUBLIC ${L_PUBLIC} PRIVATE ${L_PRIVATE})
    griplab_warnings(${name})
  else()
    # A layer with headers only (or not yet written).
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/griplab>)
    target_link_libraries(${name} INTERFACE ${L_PUBLIC})
  endif()
  add_library(griplab::${name} ALIAS ${name})
  install(TARGETS ${name} EXPORT griplabTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/griplab/${dir}
    FILES_MATCHING PATTERN "*.hpp")
endfunction()

add_subdirectory(common)
add_subdirectory(tire)
add_subdirectory(plant)
add_subdirectory(estimation)
add_subdirectory(mu_bayes)
add_subdirectory(controllers)
add_subdirectory(experiments)

if(GRIPLAB_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(GRIPLAB_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(GRIPLAB_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

# Package config so that another project can find_package(griplab) and link,
# for example, griplab::griplab_estimation alone.
include(CMakePackageConfigHelpers)
install(EXPORT griplabTargets NAMESPACE griplab:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/griplab)
configure_package_config_file(cmake/griplabConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/griplabConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/griplab)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/griplabConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/griplabConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/griplabConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/griplab)
install(DIRECTORY data/ DESTINATION ${CMAKE_INSTALL_DATADIR}/griplab/data)
