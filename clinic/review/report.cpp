// Self-contained HTML reports: inline SVG drawn here, inline CSS, no scripts,
// no external resources, so a report opens from disk on a machine with no network.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "clinic/recording/summaries.hpp"
#include "clinic/review/review.hpp"
#include "clinic/review/units.hpp"
#include "device/core/atomic_file.hpp"

namespace rehab::review {

using nlohmann::json;
using recording::SessionInfo;
using recording::SessionStore;
using recording::StateSample;

namespace {

tl::unexpected<ReviewError> fail(ErrorKind k, std::string m) { return tl::unexpected<ReviewError>({k, std::move(m)}); }

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      case '\'': o += "&#39;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string f(double v, int prec = 2) {
  if (!std::isfinite(v)) return "&ndash;";
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

std::string num_attr(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

struct Series {
  std::string name;
  std::vector<double> x, y;
  std::string color;
  bool dashed = false;
};

// 1-2-5 ticks covering [lo, hi].
std::vector<double> ticks(double lo, double hi, int target = 6) {
  std::vector<double> t;
  if (!(hi > lo)) return {lo};
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  }
  for (double v = std::ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) t.push_back(std::fabs(v) < step * 1e-9 ? 0.0 : v);
  return t;
}

std::string tick_label(double v, double span) {
  const int prec = span >= 50 ? 0 : span >= 5 ? 1 : span >= 0.5 ? 2 : 3;
  return f(v, prec);
}

// Keeps the shape of long series: min and max of each bucket.
void decimate(Series& s, std::size_t max_points) {
  const std::size_t n = s.x.size();
  if (n <= max_points) return;
  const std::size_t buckets = max_points / 2;
  std::vector<double> x, y;
  for (std::size_t b = 0; b < buckets; ++b) {
    const std::size_t a = b * n / buckets, e = (b + 1) * n / buckets;
    std::size_t imin = a, imax = a;
    for (std::size_t i = a; i < e; ++i) {
      if (s.y[i] < s.y[imin]) imin = i;
      if (s.y[i] > s.y[imax]) imax = i;
    }
    for (std::size_t i : {std::min(imin, imax), std::max(imin, imax)}) {
      x.push_back(s.x[i]);
      y.push_back(s.y[i]);
    }
  }
  s.x = std::move(x);
  s.y = std::move(y);
}

constexpr double kNsPerDay = 86'400e9;

// Ticks of a date axis (x in local days since 1970, see local_days()): whole days,
// every 1, 2, 7, 14, 28, ... days, at most ~6.
// x of a date axis: t's local wall-clock time as days since 1970, so that
// the UTC day of a tick (format_day) is the zone's date.
double local_days(std::int64_t t_utc_ns, const TimeZone& zone) {
  return (static_cast<double>(t_utc_ns) + static_cast<double>(zone.offset_seconds(t_utc_ns)) * 1e9) / kNsPerDay;
}

std::vector<double> day_ticks(double lo, double hi) {
  double step = 1;
  for (double s : {1.0, 2.0, 7.0, 14.0, 28.0, 56.0, 91.0, 182.0, 364.0, 728.0, 1820.0}) {
    step = s;
    if ((hi - lo) / s <= 6) break;
  }
  std::vector<double> t;
  for (double v = std::ceil(lo / step) * step; v <= hi; v += step) t.push_back(v);
  return t;
}

// A line plot with axes, ticks, grid and legend. equal: same scale on x and y
// (paths in the plane). markers: draw points (trends with few sessions).
// dates: x is days since 1970 (day_ticks), its ticks are dates.
std::string plot(const std::string& id, const std::string& title, const std::string& xlabel,
                 const std::string& ylabel, std::vector<Series> series, bool equal = false, bool markers = false,
                 bool dates = false) {
  const double W = 640, H = equal ? 480 : 300, L = 64, R = 16, T = 34, B = 46;
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  std::size_t points = 0;
  for (auto& s : series) {
    if (!markers) decimate(s, 2400);
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
      ++points;
    }
  }
  std::ostringstream o;
  o << "<figure class=\"plot\"><svg id=\"" << esc(id) << "\" class=\"plot-svg\" data-points=\"" << points
    << "\" viewBox=\"0 0 " << W << ' ' << H << "\" width=\"" << W << "\" height=\"" << H
    << "\" xmlns=\"http://www.w3.org/2000/svg\" role=\"img\" aria-label=\"" << esc(title) << "\">";
  o << "<text x=\"" << W / 2 << "\" y=\"20\" text-anchor=\"middle\" class=\"title\">" << esc(title) << "</text>";
  if (points == 0) {
    o << "<text x=\"" << W / 2 << "\" y=\"" << H / 2 << "\" text-anchor=\"middle\" class=\"empty\">no data</text></svg></figure>";
    return o.str();
  }
  if (x1 - x0 < 1e-12) { x0 -= 0.5; x1 += 0.5; }
  if (y1 - y0 < 1e-12) { y0 -= 0.5; y1 += 0.5; }
  const double padx = (x1 - x0) * 0.03, pady = (y1 - y0) * 0.06;
  x0 -= padx; x1 += padx; y0 -= pady; y1 += pady;
  if (dates) {  // whole days: each session lies right of its day's tick
    x0 = std::floor(x0);
    x1 = std::max(std::ceil(x1), x0 + 1);
  }
  const double pw = W - L - R, ph = H - T - B;
  if (equal) {  // same data units per pixel on both axes
    const double sx = (x1 - x0) / pw, sy = (y1 - y0) / ph;
    if (sx > sy) {
      const double c = (y0 + y1) / 2, h = sx * ph / 2;
      y0 = c - h; y1 = c + h;
    } else {
      const double c = (x0 + x1) / 2, h = sy * pw / 2;
      x0 = c - h; x1 = c + h;
    }
  }
  auto X = [&](double v) { return L + (v - x0) / (x1 - x0) * pw; };
  auto Y = [&](double v) { return T + ph - (v - y0) / (y1 - y0) * ph; };
  o << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << pw << "\" height=\"" << ph << "\" class=\"frame\"/>";
  for (double t : dates ? day_ticks(x0, x1) : ticks(x0, x1)) {
    // A date (~60 px) at the plot's right end would be cut by the figure's edge.
    const char* anchor = dates && X(t) + 32 > W ? "end" : "middle";
    o << "<line x1=\"" << num_attr(X(t)) << "\" y1=\"" << T << "\" x2=\"" << num_attr(X(t)) << "\" y2=\"" << T + ph
      << "\" class=\"grid\"/><text x=\"" << num_attr(X(t)) << "\" y=\"" << T + ph + 16
      << "\" text-anchor=\"" << anchor << "\" class=\"tick" << (dates ? " date" : "") << "\">"
      << (dates ? format_day(static_cast<std::int64_t>(std::llround(t * kNsPerDay))) : tick_label(t, x1 - x0))
      << "</text>";
  }
  for (double t : ticks(y0, y1)) {
    o << "<line x1=\"" << L << "\" y1=\"" << num_attr(Y(t)) << "\" x2=\"" << L + pw << "\" y2=\"" << num_attr(Y(t))
      << "\" class=\"grid\"/><text x=\"" << L - 6 << "\" y=\"" << num_attr(Y(t) + 4)
      << "\" text-anchor=\"end\" class=\"tick\">" << tick_label(t, y1 - y0) << "</text>";
  }
  o << "<text x=\"" << L + pw / 2 << "\" y=\"" << H - 8 << "\" text-anchor=\"middle\" class=\"label\">" << esc(xlabel)
    << "</text><text transform=\"translate(14," << T + ph / 2 << ") rotate(-90)\" text-anchor=\"middle\" class=\"label\">"
    << esc(ylabel) << "</text>";
  double ly = T + 14;
  for (const auto& s : series) {
    std::ostringstream d;
    bool pen = false;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        pen = false;
        continue;
      }
      d << (pen ? 'L' : 'M') << num_attr(X(s.x[i])) << ' ' << num_attr(Y(s.y[i]));
      pen = true;
    }
    o << "<path class=\"series\" data-name=\"" << esc(s.name) << "\" d=\"" << d.str() << "\" fill=\"none\" stroke=\""
      << s.color << "\" stroke-width=\"1.6\"" << (s.dashed ? " stroke-dasharray=\"6 4\"" : "") << "/>";
    if (markers) {
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) {
          o << "<circle cx=\"" << num_attr(X(s.x[i])) << "\" cy=\"" << num_attr(Y(s.y[i])) << "\" r=\"3\" fill=\""
            << s.color << "\"/>";
        }
      }
    }
    o << "<line x1=\"" << L + pw - 150 << "\" y1=\"" << ly - 4 << "\" x2=\"" << L + pw - 126 << "\" y2=\"" << ly - 4
      << "\" stroke=\"" << s.color << "\" stroke-width=\"2\"" << (s.dashed ? " stroke-dasharray=\"6 4\"" : "")
      << "/><text x=\"" << L + pw - 120 << "\" y=\"" << ly << "\" class=\"legend\">" << esc(s.name) << "</text>";
    ly += 16;
  }
  o << "</svg></figure>";
  return o.str();
}

std::string bars(const std::string& id, const std::string& title, const std::vector<std::string>& labels,
                 const std::vector<double>& values, const std::string& unit) {
  const double W = 640, H = 260, L = 64, T = 34, B = 40, R = 16;
  double vmax = 0;
  for (double v : values) {
    if (std::isfinite(v)) vmax = std::max(vmax, v);
  }
  if (vmax <= 0) vmax = 1;
  const double pw = W - L - R, ph = H - T - B;
  std::ostringstream o;
  o << "<figure class=\"plot\"><svg id=\"" << esc(id) << "\" class=\"plot-svg\" data-points=\"" << values.size()
    << "\" viewBox=\"0 0 " << W << ' ' << H << "\" width=\"" << W << "\" height=\"" << H
    << "\" xmlns=\"http://www.w3.org/2000/svg\" role=\"img\" aria-label=\"" << esc(title) << "\">";
  o << "<text x=\"" << W / 2 << "\" y=\"20\" text-anchor=\"middle\" class=\"title\">" << esc(title) << "</text>";
  o << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << pw << "\" height=\"" << ph << "\" class=\"frame\"/>";
  for (double t : ticks(0, vmax * 1.1)) {
    const double y = T + ph - t / (vmax * 1.1) * ph;
    o << "<line x1=\"" << L << "\" y1=\"" << num_attr(y) << "\" x2=\"" << L + pw << "\" y2=\"" << num_attr(y)
      << "\" class=\"grid\"/><text x=\"" << L - 6 << "\" y=\"" << num_attr(y + 4) << "\" text-anchor=\"end\" class=\"tick\">"
      << tick_label(t, vmax) << "</text>";
  }
  const double bw = pw / static_cast<double>(std::max<std::size_t>(values.size(), 1));
  for (std::size_t i = 0; i < values.size(); ++i) {
    const double v = std::isfinite(values[i]) ? values[i] : 0.0;
    const double h = v / (vmax * 1.1) * ph;
    const double x = L + bw * static_cast<double>(i) + bw * 0.2;
    o << "<rect class=\"bar\" data-name=\"" << esc(labels[i]) << "\" x=\"" << num_attr(x) << "\" y=\""
      << num_attr(T + ph - h) << "\" width=\"" << num_attr(bw * 0.6) << "\" height=\"" << num_attr(std::max(h, 0.5))
      << "\" fill=\"#3b6ea8\"/><text x=\"" << num_attr(x + bw * 0.3) << "\" y=\"" << num_attr(T + ph - h - 4)
      << "\" text-anchor=\"middle\" class=\"tick\">" << f(values[i], 1) << ' ' << esc(unit) << "</text><text x=\""
      << num_attr(x + bw * 0.3) << "\" y=\"" << T + ph + 18 << "\" text-anchor=\"middle\" class=\"label\">"
      << esc(labels[i]) << "</text>";
  }
  o << "</svg></figure>";
  return o.str();
}

const char* kCss = R"css(
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:24px auto;max-width:1340px;color:#1c2430;padding:0 16px}
h1{font-size:22px;margin:0 0 4px} h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #d5dbe3;padding-bottom:4px}
.meta{color:#4a5668;font-size:13px;margin-bottom:12px}
table{border-collapse:collapse;font-size:13px;margin:6px 0} th,td{border:1px solid #d5dbe3;padding:3px 8px;text-align:right}
th{background:#eef2f7} td.l,th.l{text-align:left}
.plots{display:flex;flex-wrap:wrap;gap:12px} figure.plot{margin:0;border:1px solid #d5dbe3;border-radius:4px;background:#fff}
svg .title{font-size:14px;font-weight:600} svg .tick{font-size:11px;fill:#4a5668} svg .label{font-size:12px;fill:#1c2430}
svg .legend{font-size:12px} svg .frame{fill:none;stroke:#9aa6b6} svg .grid{stroke:#e6eaf0} svg .empty{fill:#8a94a3}
.warn{color:#a04000} .footer{margin-top:24px}
@page{size:A4 portrait;margin:12mm}
@media print{
body{max-width:none;margin:0;padding:0;font-size:9pt;color:#000}
h1{font-size:14pt} h2{font-size:11pt;margin:10pt 0 4pt;break-after:avoid;page-break-after:avoid}
.plots{display:block} figure.plot{border:none;margin:0 0 4mm;break-inside:avoid;page-break-inside:avoid}
figure.plot svg{width:100%;max-width:186mm;height:auto}
table{font-size:6pt;width:100%;table-layout:fixed} th,td{padding:1px;overflow-wrap:anywhere} tr{break-inside:avoid;page-break-inside:avoid} th{background:none}
}
)css";

const char* kColors[] = {"#1f5fa8", "#c0392b", "#2e8b57", "#8e44ad", "#d68910", "#17a2b8"};

std::string page(const std::string& title, const std::string& body, const TimeZone& zone) {
  return "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + esc(title) +
         "</title><style>" + kCss + "</style></head><body>\n" + body +
         "\n<p class=\"meta footer\">Generated by RehabLink " + software_version() +
         " (rehab-review). Times in " + esc(zone.name()) + ". Self-contained: no scripts, no external resources.</p>"
         "</body></html>\n";
}

// torques: the interaction is the handle torques (SPINDLE: its forces are sensor noise).
std::string metrics_table(const std::vector<metrics::MovementMetrics>& rows, const AxisUnits& u, bool torques) {
  std::ostringstream o;
  const std::string d = u.display;
  o << "<table class=\"metrics\"><tr><th class=\"l\">block</th><th>samples</th><th>reps</th><th>time s</th>";
  for (const char* k : {"MD", "RMSD", "ROM"}) {
    for (int i = 0; i < 3; ++i) o << "<th>" << k << ' ' << u.axis[i] << " (" << d << ")</th>";
  }
  o << "<th>path (" << d << ")</th><th>mean speed (" << d << "/s)</th><th>peak speed (" << d
    << "/s)</th><th>SPARC</th><th>LDLJ</th><th>peaks</th>"
    << (torques ? "<th>|T| mean N m</th><th>|T| peak N m</th>" : "<th>|F| mean N</th><th>|F| peak N</th><th>|F| RMS N</th>")
    << "</tr>";
  for (const auto& m : rows) {
    o << "<tr><td class=\"l\">" << (m.block_index == metrics::kWholeSession ? std::string("session") : std::to_string(m.block_index))
      << "</td><td>" << m.samples << "</td><td>" << m.repetitions_completed << "</td><td>" << f(m.movement_time_s, 1)
      << "</td>";
    for (const auto* a : {&m.tracking_md_si, &m.tracking_rmsd_si, &m.rom_si}) {
      for (int i = 0; i < 3; ++i) o << "<td>" << f((*a)[static_cast<std::size_t>(i)] * u.scale, a == &m.rom_si ? 1 : u.precision) << "</td>";
    }
    o << "<td>" << f(m.path_length_si * u.scale, 1) << "</td><td>" << f(m.mean_speed_si * u.scale, 1) << "</td><td>"
      << f(m.peak_speed_si * u.scale, 1) << "</td><td>" << f(m.sparc, 3) << "</td><td>" << f(m.log_dimensionless_jerk, 3)
      << "</td><td>" << m.velocity_peaks << "</td>";
    if (torques) {
      o << "<td>" << f(m.torque_mean_Nm, 3) << "</td><td>" << f(m.torque_peak_Nm, 3) << "</td></tr>";
    } else {
      o << "<td>" << f(m.force_mean_N) << "</td><td>" << f(m.force_peak_N) << "</td><td>" << f(m.force_rms_N)
        << "</td></tr>";
    }
  }
  o << "</table>";
  return o.str();
}

ReviewResult<void> write_file(const std::string& path, const std::string& content) {
  files::AtomicFile f(path);
  if (!f.opened()) return fail(ErrorKind::kOutput, f.status().error().message);
  f.out() << content;
  if (auto c = f.commit(); !c) return fail(ErrorKind::kOutput, c.error().message);
  return {};
}

std::string session_header(const SessionInfo& s, const TimeZone& zone) {
  const auto& r = s.record;
  std::ostringstream o;
  o << "<div class=\"meta\">device <b>" << esc(r.key.device_id) << "</b> (" << units_for(s.model).model
    << "), patient <b>" << esc(r.patient_id) << "</b>, prescription " << esc(r.prescription_id) << " v"
    << r.prescription_version << "<br>started " << format_shown(r.started_utc_ns, zone) << ", "
    << (r.ended_utc_ns ? "ended " + format_shown(r.ended_utc_ns, zone) : std::string("not ended")) << " ("
    << recording::to_string(r.end_reason) << "); samples recorded " << r.samples_recorded << ", lost "
    << r.samples_lost << " in " << r.gaps << " gap(s)</div>";
  if (r.samples_lost) o << "<p class=\"warn\">" << r.samples_lost << " samples were lost in transmission; metrics use the samples received.</p>";
  return o.str();
}

}  // namespace

ReviewResult<std::string> session_report_html(SessionStore& store, const SessionInfo& s, const TimeZone& zone) {
  const auto u = units_for(s.model);
  const bool spindle = s.model == recording::DeviceModel::kSpindle;
  auto m = recording::session_metrics(store, s);
  if (!m) return fail(ErrorKind::kDatabase, m.error().message);
  auto gaps = store.gaps(s.record.key);
  auto faults = store.faults(s.record.key);
  if (!gaps || !faults) return fail(ErrorKind::kDatabase, "cannot read session " + s.record.key.session_id);

  // Read the samples, thinned to at most ~20000 for plotting.
  const std::uint64_t stride = std::max<std::uint64_t>(1, s.record.samples_recorded / 20000);
  Series ref{"reference", {}, {}, "#7f8c8d", true}, act{"actual", {}, {}, kColors[0], false};
  Series joints[3], inter[4];
  // The handle's interaction: SPINDLE measures torques at its handle (its
  // forces are only sensor noise), the ULRR the force at its handle.
  const char* sym = spindle ? "T" : "F";
  for (int i = 0; i < 3; ++i) {
    joints[i] = {std::string("joint ") + std::to_string(i + 1) + " (" + u.joint_display[i] + ")", {}, {}, kColors[i], false};
    inter[i] = {std::string(sym) + "xyz"[i], {}, {}, kColors[i + 1], false};
  }
  inter[3] = {std::string("|") + sym + "|", {}, {}, kColors[0], false};
  std::uint64_t k = 0;
  const std::int64_t t0 = s.record.started_utc_ns;
  auto st = store.for_each_sample(s.record.key, {}, [&](const StateSample& x) {
    if (k++ % stride) return true;
    const auto ms = recording::to_motion_sample(x, s.model, t0);
    ref.x.push_back(ms.reference_si[0] * u.scale);
    ref.y.push_back(ms.reference_si[1] * u.scale);
    act.x.push_back(ms.actual_si[0] * u.scale);
    act.y.push_back(ms.actual_si[1] * u.scale);
    const auto& v = spindle ? x.torque_Nm : x.force_N;
    for (int i = 0; i < 3; ++i) {
      joints[i].x.push_back(ms.t_s);
      joints[i].y.push_back(x.joint_position_si[static_cast<std::size_t>(i)] * u.joint_scale[i]);
      inter[i].x.push_back(ms.t_s);
      inter[i].y.push_back(v[static_cast<std::size_t>(i)]);
    }
    inter[3].x.push_back(ms.t_s);
    inter[3].y.push_back(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
    return true;
  });
  if (!st) return fail(ErrorKind::kDatabase, st.error().message);

  std::ostringstream b;
  b << "<h1>Session " << esc(s.record.key.session_id) << "</h1>" << session_header(s, zone);
  b << "<h2>Movement metrics</h2>";
  std::vector<metrics::MovementMetrics> rows = m->blocks;
  rows.push_back(m->session);
  b << metrics_table(rows, u, spindle);
  if (m->computed_now) b << "<p class=\"meta\">Metrics computed from the stored samples for this report.</p>";
  b << "<h2>Path and signals</h2><div class=\"plots\">";
  const std::string d = u.display;
  if (spindle) {
    // SPINDLE's task axes are the handle axis' rotations about base X and Y:
    // an orientation, not a position seen from above.
    b << plot("handle-orientation", "Handle orientation: reference vs actual", "rotation about base X (deg)",
              "rotation about base Y (deg)", {ref, act}, /*equal=*/true);
  } else {
    b << plot("path-xy", "Top view: reference vs actual path", std::string(u.axis[0]) + " (" + d + ")",
              std::string(u.axis[1]) + " (" + d + ")", {ref, act}, /*equal=*/true);
  }
  // One plot per joint unit: angles (deg) and a linear joint (mm) never share an axis.
  for (const std::string unit : {"deg", "mm", "si"}) {
    std::vector<Series> group;
    for (int i = 0; i < 3; ++i)
      if (unit == u.joint_display[i]) group.push_back(joints[i]);
    if (group.empty()) continue;
    if (unit == "deg") {
      b << plot("joint-angles", "Joint angles over time", "time (s)", "angle (deg)", group);
    } else if (unit == "mm") {
      b << plot("joint-linear", "Linear joint over time", "time (s)", "position (mm)", group);
    } else {
      b << plot("joint-positions", "Joint positions over time", "time (s)", "position (SI units)", group);
    }
  }
  if (spindle) {
    b << plot("interaction-torque", "Interaction torque at the handle", "time (s)", "torque (N m)",
              {inter[3], inter[0], inter[1], inter[2]});
  } else {
    b << plot("interaction-force", "Interaction force at the handle", "time (s)", "force (N)",
              {inter[3], inter[0], inter[1], inter[2]});
  }
  std::vector<std::string> labels;
  std::vector<double> rom;
  for (int i = 0; i < 3; ++i) {
    labels.push_back(u.axis[i]);
    rom.push_back(m->session.rom_si[static_cast<std::size_t>(i)] * u.scale);
  }
  b << bars("rom", "Range of motion per axis (session)", labels, rom, d);
  b << "</div>";
  if (!faults->empty() || !gaps->empty()) {
    b << "<h2>Faults and data gaps</h2><table><tr><th class=\"l\">time (UTC)</th><th class=\"l\">what</th></tr>";
    for (const auto& fr : *faults) {
      b << "<tr><td class=\"l\">" << format_shown(fr.t_utc_ns, zone) << "</td><td class=\"l\">fault " << fr.code
        << (fr.active ? " raised: " : " cleared: ") << esc(fr.message) << "</td></tr>";
    }
    for (const auto& g : *gaps) {
      b << "<tr><td class=\"l\">" << format_shown(g.after_utc_ns, zone) << "</td><td class=\"l\">" << g.count
        << " sample(s) lost from sequence " << g.first_missing << "</td></tr>";
    }
    b << "</table>";
  }
  return page("Session " + s.record.key.session_id, b.str(), zone);
}

ReviewResult<std::string> patient_report_html(SessionStore& store, const std::string& patient_id,
                                              const TrendOptions& options, const TimeZone& zone_in) {
  auto sel = select_trend(store, patient_id, options);
  if (!sel) return tl::unexpected(sel.error());
  const std::vector<SessionInfo>& all = sel->sessions;
  const auto u = units_for(all.front().model);
  const TimeZone& tz = zone_in;
  const std::string zone = tz.name();
  std::ostringstream b;
  b << "<h1>Patient " << esc(patient_id) << "</h1><div class=\"meta\">" << all.size() << " session(s) from "
    << format_shown(all.front().record.started_utc_ns, tz) << " to "
    << format_shown(all.back().record.started_utc_ns, tz);
  if (sel->total > all.size()) b << " (the most recent " << all.size() << " of " << sel->total << ")";
  b << "</div>";
  Series md[2], rmsd[2], rom[3], sparc{"SPARC", {}, {}, kColors[0], false}, ldlj{"LDLJ", {}, {}, kColors[1], false},
      reps{"repetitions", {}, {}, kColors[2], false};
  for (int i = 0; i < 2; ++i) {
    md[i] = {std::string("MD ") + u.axis[i], {}, {}, kColors[i], false};
    rmsd[i] = {std::string("RMSD ") + u.axis[i], {}, {}, kColors[i], true};
  }
  for (int i = 0; i < 3; ++i) rom[i] = {std::string("ROM ") + u.axis[i], {}, {}, kColors[i], false};
  std::ostringstream table;
  table << "<table><tr><th class=\"l\">started (" << zone
        << ")</th><th class=\"l\">session</th><th class=\"l\">device</th>"
           "<th class=\"l\">status</th><th>reps</th><th>MD "
        << u.axis[0] << " (" << u.display << ")</th><th>MD " << u.axis[1] << " (" << u.display << ")</th><th>ROM "
        << u.axis[0] << " (" << u.display << ")</th><th>SPARC</th><th>LDLJ</th><th>lost</th></tr>";
  bool mixed = false;
  for (const auto& s : all) {
    mixed |= s.model != all.front().model;
    auto m = recording::session_metrics(store, s);
    if (!m) return fail(ErrorKind::kDatabase, m.error().message);
    const auto& x = m->session;
    // Local days since 1970 (the UTC instant shifted by the zone's offset):
    // the axis shows them as the zone's dates (plot(..., dates)).
    const double day = local_days(s.record.started_utc_ns, tz);
    for (int i = 0; i < 2; ++i) {
      md[i].x.push_back(day);
      md[i].y.push_back(x.tracking_md_si[static_cast<std::size_t>(i)] * u.scale);
      rmsd[i].x.push_back(day);
      rmsd[i].y.push_back(x.tracking_rmsd_si[static_cast<std::size_t>(i)] * u.scale);
    }
    for (int i = 0; i < 3; ++i) {
      rom[i].x.push_back(day);
      rom[i].y.push_back(x.rom_si[static_cast<std::size_t>(i)] * u.scale);
    }
    sparc.x.push_back(day);
    sparc.y.push_back(x.sparc);
    ldlj.x.push_back(day);
    ldlj.y.push_back(x.log_dimensionless_jerk);
    reps.x.push_back(day);
    reps.y.push_back(x.repetitions_completed);
    table << "<tr><td class=\"l\">" << format_shown(s.record.started_utc_ns, tz) << "</td><td class=\"l\">"
          << esc(s.record.key.session_id) << "</td><td class=\"l\">" << esc(s.record.key.device_id)
          << "</td><td class=\"l\">" << recording::to_string(s.record.end_reason) << "</td><td>"
          << x.repetitions_completed << "</td><td>" << f(x.tracking_md_si[0] * u.scale, u.precision) << "</td><td>"
          << f(x.tracking_md_si[1] * u.scale, u.precision) << "</td><td>" << f(x.rom_si[0] * u.scale, 1) << "</td><td>"
          << f(x.sparc, 3) << "</td><td>" << f(x.log_dimensionless_jerk, 3) << "</td><td>" << s.record.samples_lost
          << "</td></tr>";
  }
  table << "</table>";
  if (mixed) b << "<p class=\"warn\">Sessions on different device models: per-axis trends mix units.</p>";
  b << "<h2>Sessions</h2>" << table.str();
  b << "<h2>Trends across sessions</h2><div class=\"plots\">";
  const std::string xl = "date (" + zone + ")";
  b << plot("trend-tracking", "Tracking error (MD, RMSD)", xl, u.display, {md[0], md[1], rmsd[0], rmsd[1]}, false, true,
            true);
  b << plot("trend-rom", "Range of motion", xl, u.display, {rom[0], rom[1], rom[2]}, false, true, true);
  b << plot("trend-smoothness", "Smoothness (SPARC, LDLJ; closer to 0 is smoother)", xl, "", {sparc, ldlj}, false,
            true, true);
  b << plot("trend-repetitions", "Repetitions completed", xl, "repetitions", {reps}, false, true, true);
  b << "</div>";
  return page("Patient " + patient_id, b.str(), tz);
}

ReviewResult<void> report_session(SessionStore& store, const SessionInfo& s, const std::string& path,
                                  const TimeZone& zone) {
  auto html = session_report_html(store, s, zone);
  if (!html) return tl::unexpected(html.error());
  return write_file(path, *html);
}

ReviewResult<void> report_patient(SessionStore& store, const std::string& patient_id, const std::string& path,
                                  const TimeZone& zone) {
  auto html = patient_report_html(store, patient_id, {}, zone);
  if (!html) return tl::unexpected(html.error());
  return write_file(path, *html);
}

}  // namespace rehab::review
