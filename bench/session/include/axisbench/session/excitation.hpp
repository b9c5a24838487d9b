#pragma once
// The identification excitation: a torque signal added to the closed loop's command.
//   excitation specs:  multisine:amp=A,f0=F0,f1=F1[,n=N]   (N log-spaced sines, Schroeder phases,
//                                                          peak A N m)
//                      prbs:amp=A,band=F                    (+-A N m, switching every 1/(2F) s)

#include <string>
#include <vector>

namespace axisbench::bench {

class Excitation {
 public:
  /// Throws std::invalid_argument naming the spec and the accepted forms.
  static Excitation parse(const std::string& spec);
  static const char* forms();
  /// Torque at time t since the excitation started, N m. Pure; no allocation.
  double at(double t_s) const;
  double peak_nm() const { return amplitude_; }
  /// The highest frequency it holds, Hz (multisine: f1; prbs: the band).
  double max_frequency_hz() const;
  const std::string& spec() const { return spec_; }

 private:
  std::string spec_;
  bool prbs_ = false;
  double amplitude_ = 0.0;
  double scale_ = 1.0;               // multisine: makes the peak equal the amplitude
  std::vector<double> frequencies_;  // multisine
  std::vector<double> phases_;
  double chip_s_ = 0.1;  // prbs
  std::vector<signed char> sequence_;
};

}  // namespace axisbench::bench
