#include "axisbench/bench/recorder.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <boost/lockfree/spsc_queue.hpp>
#include <nlohmann/json.hpp>
#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>

#include "axisbench/bench/session_csv.hpp"
#include "axisbench/can/candump.hpp"

namespace axisbench::bench {

struct Recorder::Queues {
  Queues(std::size_t rows_capacity, std::size_t frames_capacity)
      : rows(rows_capacity), frames(frames_capacity), events(256) {}
  boost::lockfree::spsc_queue<SessionRow> rows;
  boost::lockfree::spsc_queue<TappedFrame> frames;
  boost::lockfree::spsc_queue<EventRecord> events;
};

struct Recorder::Files {
  Files(const RecorderOptions& o)
      : csv((o.dir / "session.csv").string(), o.motor_count, o.with_truth),
        can_out((o.dir / "can.log").string()),
        can_log(can_out, o.can_interface, o.frame_time_offset_us) {
    if (!can_out) throw std::runtime_error("cannot write " + (o.dir / "can.log").string());
  }
  SessionCsvWriter csv;
  std::ofstream can_out;
  can::CandumpWriter can_log;
};

Recorder::Recorder(const RecorderOptions& options)
    : options_(options),
      queues_(std::make_unique<Queues>(options.row_capacity, options.frame_capacity)),
      files_(std::make_unique<Files>(options)) {
  auto file_sink = std::make_shared<spdlog::sinks::basic_file_sink_mt>(
      (options.dir / "session.log").string(), true);
  logger_ = std::make_shared<spdlog::logger>("session", file_sink);
  logger_->set_pattern("%Y-%m-%d %H:%M:%S.%e [%l] %v");
  logger_->flush_on(spdlog::level::warn);
  thread_ = HelperThread("ab-recorder", [this] { run(); });
}

Recorder::~Recorder() { stop(); }

bool Recorder::push_row(const SessionRow& row) {
  if (queues_->rows.push(row)) return true;
  rows_dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void Recorder::on_frame(const can::CanFrame& frame, bool transmitted) {
  if (!queues_->frames.push(TappedFrame{frame, transmitted})) {
    frames_dropped_.fetch_add(1, std::memory_order_relaxed);
  }
}

void Recorder::push_event(const EventRecord& e) {
  if (!queues_->events.push(e)) events_dropped_.fetch_add(1, std::memory_order_relaxed);
}

bool Recorder::drain() {
  bool any = false;
  EventRecord e;
  while (queues_->events.pop(e)) {
    any = true;
    const auto level = e.level == EventLevel::error     ? spdlog::level::err
                       : e.level == EventLevel::warning ? spdlog::level::warn
                                                        : spdlog::level::info;
    logger_->log(level, "{}", e.text.data());
    if (options_.status_line || e.level != EventLevel::info) {
      std::fprintf(stderr, "%s%s\n", e.level == EventLevel::info ? "" : "! ", e.text.data());
    }
  }
  TappedFrame f;
  while (queues_->frames.pop(f)) {
    any = true;
    if (files_->can_log.write(f.frame)) ++counters_.frames_written;
  }
  SessionRow row;
  while (queues_->rows.pop(row)) {
    any = true;
    files_->csv.on_row(row);
    ++counters_.rows_written;
    metrics_.add(row, options_.with_truth);
    lateness_us_.add(row.loop_late_us);
    compute_us_.add(row.compute_us);
    last_row_ = row;
    have_row_ = true;
  }
  return any;
}

void Recorder::flush_files() {
  ++counters_.flushes;
  const bool csv_ok = files_->csv.flush();
  files_->can_out.flush();
  if (!csv_ok || !files_->can_out) write_failed_.store(true, std::memory_order_relaxed);
  logger_->flush();
}

void Recorder::print_status(const SessionRow& r) {
  std::fprintf(stdout,
               "%7.2f s %-11s target %+.4f est %+.4f meas %+.4f err_est %+.4f err_meas %+.4f "
               "u %+.3f dist %+.3f IMU %3.0f Hz ESC %3.0f Hz\n",
               r.t_s, std::string(state_name(r.state)).c_str(), r.target_rad, r.est_angle_rad,
               r.meas_angle_rad, r.err_est_rad, r.err_meas_rad, r.u_cmd_nm, r.dist_est_nm,
               r.imu_rate_hz, r.esc_rate_hz);
  std::fflush(stdout);
}

void Recorder::run() {
  using clock = std::chrono::steady_clock;
  auto next_flush = clock::now() + std::chrono::duration<double>(options_.flush_interval_s);
  auto next_status = clock::now();
  const auto status_period = std::chrono::duration<double>(1.0 / options_.status_hz);
  for (;;) {
    const bool stopping = stop_requested_.load();
    const bool any = drain();
    const auto now = clock::now();
    if (now >= next_flush) {
      flush_files();
      next_flush = now + std::chrono::duration_cast<clock::duration>(
                             std::chrono::duration<double>(options_.flush_interval_s));
    }
    if (options_.status_line && have_row_ && now >= next_status) {
      print_status(last_row_);
      next_status = now + std::chrono::duration_cast<clock::duration>(status_period);
    }
    if (stopping && !any) break;
    if (!any) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  drain();
  flush_files();
}

void Recorder::stop() {
  if (stopped_) return;
  stopped_ = true;
  stop_requested_.store(true);
  if (thread_.joinable()) thread_.join();
  counters_.rows_dropped = rows_dropped_.load();
  counters_.frames_dropped = frames_dropped_.load();
  counters_.events_dropped = events_dropped_.load();
  files_.reset();  // closes the files
}

MicrosecondDistribution::MicrosecondDistribution()
    : histogram_(
          boost::histogram::make_histogram_with(std::vector<std::uint32_t>(), Axis(0, kRangeUs))) {}

void MicrosecondDistribution::add(double us) {
  if (!std::isfinite(us)) return;
  us = std::max(us, 0.0);
  histogram_(static_cast<int>(std::min(us, 1e9)));
  ++count_;
  sum_ += us;
  max_ = std::max(max_, us);
}

double MicrosecondDistribution::percentile(double q) const {
  // The value of rank floor(q * count) (0-based) in sorted order, as a sorted vector would give.
  const auto rank =
      std::min(count_ - 1, static_cast<std::uint64_t>(q * static_cast<double>(count_)));
  std::uint64_t below = 0;
  for (auto&& bin : boost::histogram::indexed(histogram_)) {
    below += *bin;
    if (below > rank) return std::min(static_cast<double>(bin.bin()), max_);
  }
  return max_;  // in the overflow bin
}

nlohmann::json MicrosecondDistribution::to_json() const {
  if (count_ == 0) return {{"count", 0}};
  return {{"count", count_},
          {"mean", sum_ / static_cast<double>(count_)},
          {"p50", percentile(0.5)},
          {"p99", percentile(0.99)},
          {"max", max_}};
}

nlohmann::json Recorder::timing_json() const {
  return {{"lateness_us", lateness_us_.to_json()}, {"compute_us", compute_us_.to_json()}};
}

}  // namespace axisbench::bench
