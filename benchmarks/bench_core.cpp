// Controller step for each controller, plant step, and simulate's real-time factor.
//   build/benchmarks/bench_core

#include <benchmark/benchmark.h>

#include "axisbench/control/controller_factory.hpp"
#include "axisbench/emulator/emulated_rig.hpp"
#include "axisbench/procedures/simulation.hpp"

namespace {

using namespace axisbench;

void BM_ControllerStep(benchmark::State& state, control::ControllerKind kind) {
  auto controller = control::make_controller(kind, control::ControllerParams{});
  controller->reset(0.0);
  double increment = 1e-4, applied = 0.0;
  for (auto _ : state) {
    applied = controller->step({increment, 0.1, applied});
    increment = -increment;
    benchmark::DoNotOptimize(applied);
  }
}
BENCHMARK_CAPTURE(BM_ControllerStep, adrc_emc, control::ControllerKind::kAdrcEmc);
BENCHMARK_CAPTURE(BM_ControllerStep, pid, control::ControllerKind::kCascadePid);
BENCHMARK_CAPTURE(BM_ControllerStep, ladrc, control::ControllerKind::kLinearAdrc);

void BM_PlantRk4Step(benchmark::State& state) {
  const emulator::RigModel model(emulator::RigParams{});
  emulator::RigState s = model.initial_state();
  s.held = false;
  const std::array<double, 4> target{4.1, 3.9, 0.0, 0.0};
  for (auto _ : state) {
    model.step(s, target);
    benchmark::DoNotOptimize(s);
  }
}
BENCHMARK(BM_PlantRk4Step);

// One control period of the emulated rig: 40 RK4 steps and 4 IMU samples.
void BM_EmulatedRigControlPeriod(benchmark::State& state) {
  emulator::EmulatedRig rig(emulator::RigParams{}, emulator::ImuParams{}, 1);
  rig.command({3000, 3100, 0, 0});
  rig.set_held(false);
  std::uint64_t t = 0;
  for (auto _ : state) {
    t += 20000;
    rig.advance_to(t, [](const devices::ImuSample& s) { benchmark::DoNotOptimize(s); });
  }
}
BENCHMARK(BM_EmulatedRigControlPeriod);

// Keeps the rows from being optimised away, and nothing else.
struct DiscardingSink final : bench::RowSink {
  void on_row(const bench::SessionRow& row) override { benchmark::DoNotOptimize(row); }
};

// Simulated seconds per wall second, reported as the "rtf" counter.
void BM_SimulateRealTimeFactor(benchmark::State& state) {
  bench::SimulationRequest request;
  request.profile_spec = "square:low=0,high=0.1,period=4";
  request.duration_s = 20.0;
  DiscardingSink sink;
  double simulated_s = 0.0;
  for (auto _ : state) {
    const auto summary = bench::simulate_in_memory(request, sink);
    simulated_s += static_cast<double>(summary.steps) * request.config.control.step_s;
  }
  state.counters["rtf"] = benchmark::Counter(simulated_s, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SimulateRealTimeFactor)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
