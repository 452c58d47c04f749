file(GLOB _src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER _src EXCLUDE REGEX ".*/main\\.cpp$")
add_library(griplab_experiments ${_src})
add_library(griplab::griplab_experiments ALIAS griplab_experiments)
target_include_directories(griplab_experiments PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/griplab>)
target_link_libraries(griplab_experiments PUBLIC griplab_common griplab_tire griplab_plant griplab_estimation
  griplab_mu_bayes griplab_controllers Threads::Threads CLI11::CLI11)
target_compile_definitions(griplab_experiments PRIVATE GRIPLAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
griplab_warnings(griplab_experiments)

add_executable(griplab main.cpp)
target_link_libraries(griplab PRIVATE griplab_experiments)
griplab_warnings(griplab)
install(TARGETS griplab_experiments EXPORT griplabTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS griplab RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/griplab/experiments FILES_MATCHING PATTERN "*.hpp")
# The plot script of `griplab plot`, found next to the installed binary.
install(PROGRAMS ${CMAKE_CURRENT_SOURCE_DIR}/plot/griplab_plot.py DESTINATION ${CMAKE_INSTALL_DATADIR}/griplab/plot)
