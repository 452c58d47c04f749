# A campaign as a Slurm job array on a single-node cluster started by the test
# (installs slurm-wlm and munge with apt-get if missing; skipped, exit 77, when
# that is not possible here).
add_test(NAME slurm_campaign COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm_campaign_test.sh $<TARGET_FILE:griplab> ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm_campaign PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS slurm)
