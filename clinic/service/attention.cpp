// Attention (attention.hpp): the parts' calls, composed per patient.
#include "clinic/service/attention.hpp"

namespace rehab::clinic {

Result<std::vector<PatientAttention>> attention(ClinicCore& core, const Principal& p, int days) {
  auto patients = core.directory().patients(p);
  if (!patients) return tl::unexpected(patients.error());
  auto devices = core.fleet().devices(p);
  if (!devices) return tl::unexpected(devices.error());
  std::vector<PatientAttention> out;
  out.reserve(patients->size());
  for (rx::Patient& patient : *patients) {
    PatientAttention a;
    for (const DeviceStatus& d : *devices)
      if (d.device.assigned_patient_id == patient.id) a.devices.push_back(d);
    auto rxs = core.prescriptions().prescriptions(p, {patient.id, std::nullopt});
    if (!rxs) return tl::unexpected(rxs.error());
    a.prescriptions = std::move(*rxs);
    if (core.sessions().attached()) {
      SessionQuery q;
      q.patient_id = patient.id;
      q.limit = 1;
      auto s = core.sessions().list(p, q);
      if (!s) {
        a.sessions_error = s.error().message;
      } else if (s->contains("sessions") && !(*s)["sessions"].empty()) {
        a.last_session = (*s)["sessions"][0];
      }
    } else {
      a.sessions_error = "no site database (rehab-clinic --site-db): sessions are not shown";
    }
    auto ad = core.prescriptions().adherence(p, patient.id, days);
    if (ad) a.adherence = std::move(*ad);
    else a.adherence_error = ad.error().message;
    a.patient = std::move(patient);
    out.push_back(std::move(a));
  }
  return out;
}

}  // namespace rehab::clinic
