griplab_add_layer(griplab_common common PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)
