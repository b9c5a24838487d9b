#include "axisbench/record/recorder.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <boost/lockfree/spsc_queue.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>

#include "axisbench/can/candump.hpp"
#include "axisbench/record/session_csv.hpp"
#include "axisbench/record/session_files.hpp"

namespace axisbench::bench {
namespace {
constexpr std::size_t kSessionLogReserveBytes = 64 * 1024;
}  // namespace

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
  // The abort that names a full disk is logged after the disk filled up: its line (and the rest
  // of a session's log, ~2 kB) must not need new space.
  log_reserve_ =
      std::make_unique<AppendReserve>(options.dir / "session.log", kSessionLogReserveBytes);
  thread_ = HelperThread("ab-recorder", [this] { run(); });
}

Recorder::~Recorder() { stop(); }

bool Recorder::push_row(const SessionRow& row) {
  if (queues_->rows.push(row)) return true;
  if (options_.wait_when_full) {
    while (!queues_->rows.push(row)) std::this_thread::yield();
    return true;
  }
  rows_dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void Recorder::on_frame(const can::CanFrame& frame, bool transmitted) {
  const TappedFrame tapped{frame, transmitted};
  if (options_.wait_when_full) {
    while (!queues_->frames.push(tapped)) std::this_thread::yield();
    return;
  }
  if (!queues_->frames.push(tapped)) {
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
    const auto level = e.level == EventLevel::kError     ? spdlog::level::err
                       : e.level == EventLevel::kWarning ? spdlog::level::warn
                                                         : spdlog::level::info;
    logger_->log(level, "{}", e.text.data());
    if (options_.status_line || e.level != EventLevel::kInfo) {
      console_.event(e.level == EventLevel::kInfo ? "" : "! ", e.text.data());
    }
  }
  TappedFrame f;
  while (queues_->frames.pop(f)) {
    any = true;
    if (files_->can_log.write(f.frame)) ++frames_unflushed_;
  }
  SessionRow row;
  while (queues_->rows.pop(row)) {
    any = true;
    files_->csv.on_row(row);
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
  // Written means handed to the OS without error: rows as the CSV writer counts them, frames
  // at a flush that succeeded (a lower bound once one failed).
  counters_.rows_written = files_->csv.rows_written();
  counters_.rows_not_written = files_->csv.rows_lost();
  if (files_->can_out) {
    counters_.frames_written += frames_unflushed_;
  } else {
    counters_.frames_not_written += frames_unflushed_;
  }
  frames_unflushed_ = 0;
  if (!csv_ok || !files_->can_out) write_failed_.store(true, std::memory_order_relaxed);
  logger_->flush();
}

std::string status_line_text(const SessionRow& r) {
  // Fits 100 columns: what an operator watches (target, accelerometer angle, the estimated
  // tracking error, the command, the rig's rates), with units; the rest is in session.csv.
  // A drift warning takes the rates' place: the estimate leaving the accelerometer matters more.
  if (r.drift_warning) {
    return fmt::format(
        "{:7.1f}s {:<11} tgt {:+.3f} acc {:+.3f} rad err {:+.1f} mrad u {:+.2f} N m "
        "DRIFT {:+.3f} rad",
        r.t_s, state_name(r.state), r.target_rad, r.meas_angle_rad, r.err_est_rad * 1e3, r.u_cmd_nm,
        r.drift_rad);
  }
  return fmt::format(
      "{:7.1f}s {:<11} tgt {:+.3f} acc {:+.3f} rad err {:+.1f} mrad u {:+.2f} N m "
      "IMU {:.0f} ESC {:.0f} Hz",
      r.t_s, state_name(r.state), r.target_rad, r.meas_angle_rad, r.err_est_rad * 1e3, r.u_cmd_nm,
      r.imu_rate_hz, r.esc_rate_hz);
}

Console::Console(std::FILE* status, std::FILE* events)
    : status_(status),
      events_(events),
      status_is_tty_(::isatty(::fileno(status)) == 1),
      same_terminal_(status_is_tty_ && ::isatty(::fileno(events)) == 1) {}

bool Console::put(std::FILE* stream, bool& ok, const char* a, const char* b, const char* end) {
  if (!ok) return false;
  // A closed pipe or a hung-up terminal: stop printing (the signal handler has asked the
  // session to spool down); the files keep everything.
  if (std::fputs(a, stream) < 0 || std::fputs(b, stream) < 0 || std::fputs(end, stream) < 0 ||
      std::fflush(stream) != 0) {
    ok = false;
  }
  return ok;
}

void Console::status(const std::string& line) {
  if (status_is_tty_) {
    put(status_, status_ok_, "\r", line.c_str(), "\x1b[K");  // one line, redrawn in place
    status_pending_ = true;
  } else {
    put(status_, status_ok_, "", line.c_str(), "\n");
  }
}

void Console::event(const char* prefix, const char* text) {
  if (status_pending_ && same_terminal_) put(status_, status_ok_, "", "", "\n");
  status_pending_ = false;
  put(events_, events_ok_, prefix, text, "\n");
}

void Console::close() {
  if (status_pending_) put(status_, status_ok_, "", "", "\n");
  status_pending_ = false;
}

void Recorder::run() {
  using Clock = std::chrono::steady_clock;
  auto next_flush = Clock::now() + std::chrono::duration<double>(options_.flush_interval_s);
  auto next_status = Clock::now();
  // A terminal redraws the line in place at status_hz; a pipe or file gets one line a second.
  const auto status_period =
      std::chrono::duration<double>(console_.redraws() ? 1.0 / options_.status_hz : 1.0);
  for (;;) {
    const bool stopping = stop_requested_.load();
    const std::uint64_t sync_wanted = sync_requested_.load();
    const bool any = drain();
    const auto now = Clock::now();
    if (now >= next_flush || sync_wanted > sync_done_.load()) {
      flush_files();
      next_flush = now + std::chrono::duration_cast<Clock::duration>(
                             std::chrono::duration<double>(options_.flush_interval_s));
      if (sync_wanted > sync_done_.load()) {
        const std::lock_guard lock(sync_mutex_);
        sync_done_.store(sync_wanted);
        sync_cv_.notify_all();
      }
    }
    if (options_.status_line && have_row_ && now >= next_status) {
      console_.status(status_line_text(last_row_));
      next_status = now + std::chrono::duration_cast<Clock::duration>(status_period);
    }
    if (!console_loss_logged_ && (!console_.status_ok() || !console_.events_ok())) {
      console_loss_logged_ = true;
      logger_->warn(
          "the console ({}) cannot be written (a closed pipe or a hung-up terminal): "
          "printing stopped, the session carries on",
          console_.status_ok() ? "stderr" : "stdout");
    }
    if (stopping && !any) break;
    if (!any) {
      std::unique_lock lock(sync_mutex_);
      sync_cv_.wait_for(lock, std::chrono::milliseconds(2), [this] {
        return sync_requested_.load() > sync_done_.load() || stop_requested_.load();
      });
    }
  }
  drain();
  flush_files();
  console_.close();
  const std::lock_guard lock(sync_mutex_);
  writer_done_ = true;
  sync_cv_.notify_all();
}

void Recorder::sync() {
  std::unique_lock lock(sync_mutex_);
  const std::uint64_t ticket = sync_requested_.fetch_add(1) + 1;
  sync_cv_.notify_all();
  sync_cv_.wait(lock, [this, ticket] { return sync_done_.load() >= ticket || writer_done_; });
}

void Recorder::stop() {
  if (stopped_) return;
  stopped_ = true;
  {
    const std::lock_guard lock(sync_mutex_);
    stop_requested_.store(true);
    sync_cv_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
  counters_.rows_dropped = rows_dropped_.load();
  counters_.frames_dropped = frames_dropped_.load();
  counters_.events_dropped = events_dropped_.load();
  files_.reset();  // closes the files
  logger_->flush();
  log_reserve_->release();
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
