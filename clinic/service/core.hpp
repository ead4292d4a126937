#pragma once
// ClinicCore: the prescription manager's logic between its callers (the
// HTTP API, clinic/api; a local console; the DDS link, clinic/dds) and its
// ClinicStore, in seven parts over one ServiceContext (store, lock, clock):
//   auth()          Authentication (authentication.hpp; password hashing: passwords.hpp)
//   directory()     Directory: therapists, patients, care teams, devices, audit (directory.hpp)
//   prescriptions() Prescriptions: validation, versions, adherence (prescriptions.hpp)
//   deliveries()    Deliveries: topic targets, acknowledgements, changes for the link (deliveries.hpp)
//   fleet()         Fleet: live device status, recording state, health (fleet.hpp)
//   sessions()      Sessions: recorded sessions, results, reports, trends from the site database (sessions.hpp)
//   calibrations()  Calibrations: a device's calibration from request to result, decision and application (calibrations.hpp)
//
//  - Authentication: therapist login (Argon2id), session tokens that expire
//    (idle and absolute), throttling of password guesses (LoginThrottle,
//    clinic/service/throttle.hpp: by account and source, capped back-off).
//  - Authorisation: every call takes the Principal it acts for; only
//    authenticated therapists read or change data, only admins manage
//    therapists; a local console (file access to the database) acts as admin.
//
// Access rule (also in deploy/clinic/README.md, "Who sees which patient"):
//  - A patient is treated by its responsible therapist (Patient::therapist_id)
//    and the therapists of its care team (Patient::care_team). Admins (and a
//    local console) see and change everything.
//  - A therapist sees and changes only the patients they treat: the patient
//    list is filtered; the patient, its identity (each read audited by the
//    store), adherence, prescriptions (list, read, history, validate,
//    prescribe, revoke) and device assignments are refused for the others.
//  - Who treats a patient (therapist_id, care_team) is changed by the
//    responsible therapist or an admin; a care-team member gets 403. A
//    therapist registers patients into their own care (therapist_id: self).
//  - Devices: a therapist sees, assigns and prescribes on unassigned devices
//    and devices assigned to patients they treat; a visible unassigned
//    device's last prescription is shown only if it is for such a patient.
//  - Sessions (the site database): a session is its recorded patient's; a
//    therapist lists, reads and gets the reports and trends of the sessions
//    of the patients they treat only (sessions.hpp).
//  - Audit log: a therapist reads entries of their own actions, of their own
//    account, and of the patients they treat and those patients'
//    prescriptions; device entries (which name former patients) are admins'.
//  - A refused patient-, prescription- or device-scoped call is answered
//    kNotFound (404) with the same message as for an id that does not exist
//    ("... does not exist or is not in your care"): patient ids may be
//    chosen at registration (e.g. a record number), so their existence is
//    itself information; a list naming such a patient (prescriptions of
//    patient_id) is empty. Calls on a patient the caller does see but may not
//    make (changing who treats it) are kForbidden (403). Both are audited as
//    "access.denied" (actor, entity, detail {action, status}), identically for
//    an existing and a missing id. Successful reads of recorded sessions
//    are "record.read" (Sessions, deduplicated per user, record and action).
//
// Thread safety: every public member of every part is thread-safe. Store
// access is serialised by one mutex (ServiceContext); password hashing runs
// outside it.
#include <memory>

#include "clinic/service/authentication.hpp"
#include "clinic/service/calibrations.hpp"
#include "clinic/service/context.hpp"
#include "clinic/service/deliveries.hpp"
#include "clinic/service/directory.hpp"
#include "clinic/service/fleet.hpp"
#include "clinic/service/prescriptions.hpp"
#include "clinic/service/sessions.hpp"
#include "clinic/service/types.hpp"

namespace rehab::clinic {

class ClinicCore {
 public:
  using Clock = ServiceContext::Clock;
  // clock: ns since 1970 (empty: the system clock).
  ClinicCore(std::unique_ptr<rx::ClinicStore> store, CoreOptions options = {}, Clock clock = {});
  ~ClinicCore();
  ClinicCore(const ClinicCore&) = delete;
  ClinicCore& operator=(const ClinicCore&) = delete;

  std::int64_t now() const { return context_.now(); }
  const CoreOptions& options() const { return context_.options(); }
  int schema_version() const;

  Authentication& auth() { return auth_; }
  Directory& directory() { return directory_; }
  Prescriptions& prescriptions() { return prescriptions_; }
  Deliveries& deliveries() { return deliveries_; }
  Fleet& fleet() { return fleet_; }
  Sessions& sessions() { return sessions_; }
  Calibrations& calibrations() { return calibrations_; }

 private:
  mutable ServiceContext context_;
  Authentication auth_;
  Directory directory_;
  Deliveries deliveries_;
  Prescriptions prescriptions_;
  Fleet fleet_;
  Sessions sessions_;
  Calibrations calibrations_;
};

}  // namespace rehab::clinic
