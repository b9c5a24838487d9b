// Cost of the DroneCAN codec on the control path: per-message encode and decode, and the
// transport work around a RawIMU transfer (7-9 frames at 200 Hz). Run: bench_codec
#include <array>
#include <cstdint>

#include <benchmark/benchmark.h>

#include "axisbench/dronecan/messages.hpp"
#include "axisbench/dronecan/reassembly.hpp"
#include "axisbench/dronecan/transport.hpp"

namespace {

using namespace axisbench;
using namespace axisbench::dronecan;

RawCommand make_command(std::uint8_t n) {
  RawCommand m;
  m.cmd_count = n;
  for (std::uint8_t i = 0; i < n; ++i) m.cmd[i] = static_cast<std::int16_t>(1000 + 517 * i);
  return m;
}

EscStatus make_status() {
  EscStatus m;
  m.error_count = 7;
  m.voltage = 16.4F;
  m.current = 3.25F;
  m.temperature = 310.0F;
  m.rpm = 12345;
  m.power_rating_pct = 40;
  m.esc_index = 2;
  return m;
}

RawImu make_imu(std::uint8_t covariance) {
  RawImu m;
  m.timestamp_us = 123456789;
  m.integration_interval = 0.005F;
  m.rate_gyro_latest = {0.01F, -0.02F, 0.03F};
  m.rate_gyro_integral = {5e-5F, -1e-4F, 1.5e-4F};
  m.accelerometer_latest = {0.1F, -0.2F, 9.81F};
  m.accelerometer_integral = {5e-4F, -1e-3F, 0.049F};
  m.covariance_count = covariance;
  for (std::uint8_t i = 0; i < covariance; ++i) m.covariance[i] = 0.01F * static_cast<float>(i + 1);
  return m;
}

NodeStatus make_node_status() {
  NodeStatus m;
  m.uptime_sec = 3600;
  m.health = NodeStatus::kHealthOk;
  m.mode = NodeStatus::kModeOperational;
  return m;
}

template <class Msg>
void encode_bench(benchmark::State& state, const Msg& msg) {
  std::array<std::uint8_t, Msg::kMaxEncodedSize> buf{};
  for (auto _ : state) {
    benchmark::DoNotOptimize(msg);
    auto n = encode(msg, buf);
    benchmark::DoNotOptimize(n);
    benchmark::ClobberMemory();
  }
}

template <class Msg>
void decode_bench(benchmark::State& state, const Msg& msg) {
  std::array<std::uint8_t, Msg::kMaxEncodedSize> buf{};
  const std::size_t n = encode(msg, buf).value();
  const std::span<const std::uint8_t> payload(buf.data(), n);
  Msg out;
  for (auto _ : state) {
    benchmark::ClobberMemory();  // the payload bytes are "new" every iteration
    auto st = decode(payload, out);
    benchmark::DoNotOptimize(st);
    benchmark::DoNotOptimize(out);
  }
}

void BM_Encode_RawCommand4(benchmark::State& s) { encode_bench(s, make_command(4)); }
void BM_Decode_RawCommand4(benchmark::State& s) { decode_bench(s, make_command(4)); }
void BM_Encode_RawCommand8(benchmark::State& s) { encode_bench(s, make_command(8)); }
void BM_Decode_RawCommand8(benchmark::State& s) { decode_bench(s, make_command(8)); }
void BM_Encode_EscStatus(benchmark::State& s) { encode_bench(s, make_status()); }
void BM_Decode_EscStatus(benchmark::State& s) { decode_bench(s, make_status()); }
void BM_Encode_RawImu(benchmark::State& s) { encode_bench(s, make_imu(0)); }
void BM_Decode_RawImu(benchmark::State& s) { decode_bench(s, make_imu(0)); }
void BM_Encode_RawImuCov6(benchmark::State& s) { encode_bench(s, make_imu(6)); }
void BM_Decode_RawImuCov6(benchmark::State& s) { decode_bench(s, make_imu(6)); }
void BM_Encode_NodeStatus(benchmark::State& s) { encode_bench(s, make_node_status()); }
void BM_Decode_NodeStatus(benchmark::State& s) { decode_bench(s, make_node_status()); }

BENCHMARK(BM_Encode_RawCommand4);
BENCHMARK(BM_Decode_RawCommand4);
BENCHMARK(BM_Encode_RawCommand8);
BENCHMARK(BM_Decode_RawCommand8);
BENCHMARK(BM_Encode_EscStatus);
BENCHMARK(BM_Decode_EscStatus);
BENCHMARK(BM_Encode_RawImu);
BENCHMARK(BM_Decode_RawImu);
BENCHMARK(BM_Encode_RawImuCov6);
BENCHMARK(BM_Decode_RawImuCov6);
BENCHMARK(BM_Encode_NodeStatus);
BENCHMARK(BM_Decode_NodeStatus);

// Encode + split of one RawIMU transfer into frames (what the emulated IMU does at 200 Hz).
void BM_EncodeSplit_RawImu(benchmark::State& state) {
  const RawImu imu = make_imu(static_cast<std::uint8_t>(state.range(0)));
  Transmitter tx(60);
  std::array<std::uint8_t, RawImu::kMaxEncodedSize> buf{};
  std::array<can::CanFrame, 18> frames{};
  for (auto _ : state) {
    const std::size_t n = encode(imu, buf).value();
    auto r = tx.send(RawImu::kType, kPriorityMedium, std::span(buf).first(n), 0, frames);
    benchmark::DoNotOptimize(r);
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EncodeSplit_RawImu)->Arg(0)->Arg(6)->Arg(36);

// Reassembly + decode of one RawIMU transfer from its frames (the bench's receive path).
void BM_ReassembleDecode_RawImu(benchmark::State& state) {
  const RawImu imu = make_imu(static_cast<std::uint8_t>(state.range(0)));
  std::array<std::uint8_t, RawImu::kMaxEncodedSize> buf{};
  const std::size_t n = encode(imu, buf).value();
  const auto types = bench_data_types();
  Reassembler rx(types);
  std::array<std::array<can::CanFrame, 18>, 32> sets{};  // one set per transfer id
  std::size_t frame_count_per_set = 0;
  for (std::uint8_t tid = 0; tid < 32; ++tid) {
    OutgoingTransfer t{RawImu::kType.id, RawImu::kType.signature, kPriorityMedium, 60, tid, 0};
    frame_count_per_set = split_transfer(t, std::span(buf).first(n), sets[tid]).frames;
  }
  std::uint64_t now = 1;
  std::size_t tid = 0;
  RawImu out;
  for (auto _ : state) {
    for (std::size_t i = 0; i < frame_count_per_set; ++i) {
      can::CanFrame f = sets[tid][i];
      f.timestamp_us = now += 10;
      const RxResult r = rx.push(f);
      if (r.status == RxStatus::kTransfer) {
        auto st = decode(r.transfer.payload, out);
        benchmark::DoNotOptimize(st);
      }
    }
    tid = (tid + 1) % 32;
  }
  if (rx.counters().transfers != static_cast<std::uint64_t>(state.iterations())) {
    state.SkipWithError("transfers lost");
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["frames"] = static_cast<double>(frame_count_per_set);
}
BENCHMARK(BM_ReassembleDecode_RawImu)->Arg(0)->Arg(6)->Arg(36);

}  // namespace

BENCHMARK_MAIN();
