#pragma once
// The IMU as the control loop sees it: samples in (from the bus or the in-process emulator),
// one angle increment per control step out. The increment comes from the gyro's integral over
// each sample (DroneCAN RawIMU rate_gyro_integral), which, unlike one rate sample, loses nothing
// between samples.
//
// The sensor integrates without pause, so consecutive samples tile the sensor's time: each
// sample's integral is counted once and in full, whatever its arrival time (a bus or an
// emulator that stalls delivers samples in bunches; their receive times say nothing about the
// intervals they cover). When no sample has arrived for longer than the gap limit the link
// bridges the silence with the latest rate and says so; the bridged stretch is a debt that the
// late samples, when they come, pay back (their integral replaces the guess). Samples the
// sender says were lost (a DroneCAN transfer-ID gap) are not coming: their stretch keeps the
// guess. A debt older than the latency limit is written off (the sensor was silent, not late).
//
// Sample time: a sender that stamps its samples (DroneCAN RawIMU `timestamp`, non-zero) gives
// each sample's time on its own clock; the link maps it to the bench clock with the offset
// estimated by minimum-delay tracking (the least receive-minus-stamp delay seen, allowed to creep
// up by kClockCreep of the elapsed time so a sender clock slower than the bench's is followed),
// so a frame held in a queue keeps its sample time instead of taking its late arrival's. The
// excess delay over that minimum is the jitter, counted. A sender that leaves it 0 (AP_Periph)
// is timed by its receive time.
// Pure computation; time is passed in.

#include <array>
#include <cstdint>
#include <string_view>

namespace axisbench::devices {

using Vec3 = std::array<double, 3>;

/// One IMU sample in the body frame (FRD), SI units.
struct ImuSample {
  std::uint64_t t_us = 0;       ///< receive time (the interval's end plus the bus latency)
  std::uint64_t sensor_us = 0;  ///< the sender's stamp of the interval's end; 0 = none
  Vec3 rate_rad_s{};            ///< latest gyro rate
  Vec3 rate_integral_rad{};     ///< gyro integral over the interval
  double integration_interval_s = 0.0;
  Vec3 accel_mps2{};  ///< latest specific force
  /// Samples the sender published just before this one that never arrived (from the transfer-ID
  /// sequence); 0 when none are known lost.
  std::uint32_t lost_before = 0;
};

/// Which body axis the rig's pivot is on, and the sign from body rotation to rig angle.
struct ImuAxisMapping {
  int axis = 0;  ///< 0: body x (roll), 1: body y (pitch)
  int sign = 1;  ///< +1 or -1

  /// Parses "x", "y", "-x" or "-y"; throws std::invalid_argument listing them otherwise.
  static ImuAxisMapping parse(std::string_view text);

  double about_axis(const Vec3& body) const { return sign * body[static_cast<std::size_t>(axis)]; }
  /// A body vector with `value` (rig convention) about the pivot axis and zero elsewhere.
  Vec3 body_vector(double value) const {
    Vec3 v{};
    v[static_cast<std::size_t>(axis)] = sign * value;
    return v;
  }
  /// Tilt about the pivot from gravity in the accelerometer's specific force (FRD: at rest and
  /// level it reads (0, 0, -g)).
  double tilt_rad(const Vec3& specific_force) const;
};

/// What one control step gets from the IMU.
struct ImuStepMeasurement {
  double angle_increment_rad = 0.0;  ///< about the pivot, bias removed
  double rate_rad_s = 0.0;           ///< increment / step, bias removed
  double accel_tilt_rad = 0.0;       ///< mean tilt of this step's samples (last known if none)
  int samples = 0;                   ///< samples that arrived during the step
  bool extrapolated = false;         ///< part of the increment is latest-rate x time
  double extrapolated_s = 0.0;
  double covered_s = 0.0;  ///< time the increment accounts for
  double age_s = 0.0;      ///< how old the newest accounted sample is at the step
};

struct ImuLinkCounters {
  std::uint64_t samples = 0;
  std::uint64_t out_of_order = 0;  ///< samples older than the last one, dropped
  std::uint64_t non_finite = 0;    ///< samples with NaN/inf fields, dropped
  std::uint64_t extrapolated_steps = 0;
  std::uint64_t lost_samples = 0;  ///< reported lost by the sender's sequence (lost_before)
  std::uint64_t late_samples = 0;  ///< arrived after their stretch was bridged; guess replaced
  double written_off_s = 0.0;      ///< bridged time never covered by a late sample
  /// Samples timed by the sender's stamp (the rest by their receive time).
  std::uint64_t timestamped_samples = 0;
  /// Receive delay beyond the tracked minimum, over the timestamped samples.
  double timestamp_jitter_max_s = 0.0;
  double timestamp_jitter_sum_s = 0.0;
  /// Times the offset was re-taken because the sender's clock went back or jumped by more
  /// than kClockResyncS (the sender restarted or its clock was set).
  std::uint64_t clock_resyncs = 0;
};

class ImuLink {
 public:
  /// How fast the estimated offset may grow (s per s of sender time): a sender clock up to
  /// this much slower than the bench's is followed without counting its drift as jitter.
  static constexpr double kClockCreep = 2e-4;
  /// A receive delay this far above the tracked minimum is not jitter but a clock change.
  static constexpr double kClockResyncS = 1.0;

  /// `expected_period_s`: the IMU's nominal sample period; a silence longer than
  /// `gap_factor` periods is bridged by extrapolation; samples arriving up to
  /// `latency_periods` periods after their stretch was bridged still replace the guess.
  explicit ImuLink(ImuAxisMapping mapping, double expected_period_s, double gap_factor = 1.5,
                   double latency_periods = 10.0);

  /// Forgets the accounting and the counters (not the sender's clock offset); the next sample
  /// starts the accounting at `now_us`.
  void reset(std::uint64_t now_us);

  /// Takes a sample (its t_us is the receive time; its sensor_us, when non-zero, the sender's
  /// stamp, which then times it). Drops (and counts) non-finite or out-of-order ones. Samples
  /// received before the reset time count nothing (they were queued while nobody read); the first
  /// one received after it counts only the part of its interval after the reset time; every later
  /// one counts its whole integral.
  void push(const ImuSample& sample);

  /// Closes the control step ending at `now_us`: returns the angle increment accounted since the
  /// previous call, with `bias_rad_s` (about the pivot) removed.
  ImuStepMeasurement take_step(std::uint64_t now_us, double step_s, double bias_rad_s);

  const ImuLinkCounters& counters() const { return counters_; }
  const ImuAxisMapping& mapping() const { return mapping_; }
  /// Time (bench clock) of the last accepted sample (0 before any).
  std::uint64_t last_sample_us() const { return last_sample_us_; }

 private:
  ImuAxisMapping mapping_;
  std::uint64_t expected_period_us_;
  double gap_factor_;
  double max_debt_s_;
  ImuLinkCounters counters_;
  std::uint64_t reset_us_ = 0;
  bool counted_any_ = false;              ///< a sample received after the reset has been counted
  std::uint64_t accounted_until_us_ = 0;  ///< receive time of the newest sample, or bridge end
  std::uint64_t last_sample_us_ = 0;
  double latest_rate_ = 0.0;
  double latest_tilt_ = 0.0;
  /// Takes `seconds` off the debt; returns the guess for them when `replace` (the caller swaps
  /// it for the measured integral), 0 when the guess stands.
  double pay_debt(double seconds, bool replace);
  /// The bench-clock time of a stamped sample (updates the offset estimate and the jitter).
  std::uint64_t sample_time_us(std::uint64_t receive_us, std::uint64_t sensor_us);
  bool clock_synced_ = false;
  std::uint64_t last_sensor_us_ = 0;
  double clock_offset_us_ = 0.0;  ///< receive minus stamp, minimum tracked
  // Bridged by extrapolation and not yet covered by a sample: time and guessed increment.
  double debt_s_ = 0.0;
  double debt_increment_ = 0.0;
  // Accumulated over the current step:
  double increment_ = 0.0;
  double accounted_s_ = 0.0;
  double tilt_sum_ = 0.0;
  int step_samples_ = 0;
};

}  // namespace axisbench::devices
