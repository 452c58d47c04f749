// The griplab command line: dispatch to one command per file
// (experiments/<name>_command.cpp). An InputError becomes a one-line message
// on stderr and exit code 2; any other failure is internal, exit code 1.
#pragma once

namespace CLI {
class App;
}

namespace griplab {

int cli_main(int argc, char** argv);

// Each command parses its own arguments (argv[0] is the command name) with
// parse_args: on --help / -h it prints the command's help on stdout and
// rethrows (cli_main returns 0); any other parse error reaches cli_main.
void parse_args(CLI::App& app, int argc, char** argv);

int cmd_run(int argc, char** argv);
int cmd_compare(int argc, char** argv);
int cmd_campaign(int argc, char** argv);
int cmd_merge(int argc, char** argv);
int cmd_estimate(int argc, char** argv);
int cmd_extract(int argc, char** argv);
int cmd_tire(int argc, char** argv);
int cmd_observability(int argc, char** argv);
int cmd_plot(int argc, char** argv);
int cmd_replay(int argc, char** argv);

}  // namespace griplab
