#include "axisbench/cli/cli.hpp"

int main(int argc, char** argv) { return axisbench::bench::run_cli(argc, argv); }
