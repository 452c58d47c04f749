griplab_add_layer(griplab_mu_bayes mu_bayes PUBLIC griplab_common griplab_tire)
# The per-step loops over the hypotheses (friction_estimator.cpp: the
# branch-free exp and its clamp) vectorise only when the compiler may ignore
# floating-point exception flags, which nothing here reads. Results are the
# same: no operation changes, only how many lanes run at once.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(griplab_mu_bayes PRIVATE -fno-trapping-math)
endif()
