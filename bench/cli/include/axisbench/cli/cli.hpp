#pragma once
// The `axisbench` command line (CLI11). Exit status: see kExit*.

#include "axisbench/cli/exit_status.hpp"
#include "axisbench/procedures/procedure_result.hpp"

namespace axisbench::bench {

/// The exit status of a procedure's result: completed 0, aborted 3, refused 4.
int exit_status(const ProcedureResult& result);

int run_cli(int argc, char** argv);

}  // namespace axisbench::bench
