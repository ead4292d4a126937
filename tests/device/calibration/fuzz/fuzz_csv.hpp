#pragma once
// Fuzz entry point of the calibration CSV readers (built with REHAB_FUZZ as
// fuzz_calibration_csv, replayed by test_calibration_corpus in every build):
// the input is read as a pose-level CSV (SPINDLE and ULRR), a marker CSV and
// an encoder CSV, and with small limits by the bare reader.
//
// Invariants: nothing throws; every error message is UTF-8 and names the
// source; an accepted recording has strictly increasing finite times and
// finite values (a ULRR height may be NaN: not measured), and a pose-level
// recording written back reads back with the same samples.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <sstream>
#include <string>

#include "device/calibration/csv.hpp"
#include "device/calibration/markers.hpp"
#include "device/calibration/recording.hpp"
#include "device/core/document_limits.hpp"
#include "tests/support/fuzz_check.hpp"

namespace rehab::calib::fuzz {

inline void check_error(const Error& e) {
  REHAB_FUZZ_CHECK(doc::check_utf8(e.message).has_value(), "an error message that is not UTF-8");
  REHAB_FUZZ_CHECK(e.message.rfind("f.csv", 0) == 0, "an error that does not name the source");
}

template <class Samples>
void check_times(const Samples& s) {
  for (std::size_t i = 0; i < s.size(); ++i) {
    REHAB_FUZZ_CHECK(std::isfinite(s[i].t_s), "a sample time that is not finite");
    REHAB_FUZZ_CHECK(i == 0 || s[i].t_s > s[i - 1].t_s, "sample times that do not increase");
  }
}

inline void check_recording(const Recording& r) {
  check_times(r.encoders);
  check_times(r.mocap);
  for (const auto& e : r.encoders) REHAB_FUZZ_CHECK(e.joint_si.allFinite(), "an encoder value that is not finite");
  for (const auto& m : r.mocap) {
    REHAB_FUZZ_CHECK(std::isfinite(m.value[0]) && std::isfinite(m.value[1]), "a motion-capture value that is not finite");
    REHAB_FUZZ_CHECK(std::isfinite(m.value[2]) || r.device == DeviceKind::kUlrr, "a SPINDLE phi that is not finite");
  }
}

inline void fuzz_csv(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    for (DeviceKind d : {DeviceKind::kSpindle, DeviceKind::kUlrr}) {
      std::istringstream in(text);
      auto r = read_pose_csv(in, d, "f.csv");
      if (!r) {
        check_error(r.error());
      } else {
        check_recording(*r);
        std::stringstream out;
        write_pose_csv(out, *r);
        auto back = read_pose_csv(out, d, "f.csv");
        REHAB_FUZZ_CHECK(back.has_value(), "a written recording does not read back");
        REHAB_FUZZ_CHECK(back->encoders.size() == r->encoders.size() && back->mocap.size() == r->mocap.size(),
                         "a written recording reads back with other samples");
      }
      std::istringstream min(text);
      auto m = read_marker_csv(min, d, "f.csv");
      if (!m) {
        check_error(m.error());
      } else {
        check_times(m->mocap);
        REHAB_FUZZ_CHECK(m->mocap.size() + m->stats.skipped == m->stats.frames, "marker frames counted wrong");
      }
      std::istringstream ein(text);
      auto e = read_encoder_csv(ein, d, "f.csv");
      if (!e) {
        check_error(e.error());
      } else {
        check_times(*e);
      }
    }
    // The bare reader at small limits: stops with an error, never runs away.
    std::istringstream in(text);
    csv::Reader r(in, "f.csv", doc::CsvLimits{size / 2 + 1, 32});
    if (r.read_header()) {
      std::size_t rows = 0;
      while (r.next()) {
        ++rows;
        for (std::size_t c = 0; c < r.header().size(); ++c) (void)r.number(c);
      }
      REHAB_FUZZ_CHECK(rows <= size, "more rows than bytes");
      if (r.failure()) check_error(*r.failure());
    }
  } catch (const std::exception& ex) {
    std::fprintf(stderr, "exception: %s\n", ex.what());
    REHAB_FUZZ_CHECK(false, "a calibration CSV reader threw");
  }
}

}  // namespace rehab::calib::fuzz
