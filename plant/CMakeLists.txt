# ODE stays private: no ODE type appears in a public plant header.
griplab_add_layer(griplab_plant plant PUBLIC griplab_common griplab_tire PRIVATE PkgConfig::ODE)
