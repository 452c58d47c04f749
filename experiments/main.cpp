// griplab: the command-line front end (SPEC "The command line").
#include "experiments/cli.hpp"

int main(int argc, char** argv) { return griplab::cli_main(argc, argv); }
