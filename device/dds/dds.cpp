#include "device/dds/dds.hpp"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <mutex>
#include <regex>
#include <sstream>
#include <thread>

#include <fastdds/dds/log/Log.hpp>
#include <fastdds/rtps/transport/TCPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/config.h>
#include <fastrtps/utils/IPLocator.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include "idl/contract/ids.hpp"
#include "device/core/data_dir.hpp"
#include "device/dds/fastdds_log.hpp"

namespace rehab::dds {

using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using RC = eprosima::fastrtps::types::ReturnCode_t;

std::string default_profiles_file() {
  if (const char* env = std::getenv("REHAB_DDS_PROFILES"); env != nullptr && *env != '\0') return env;
  // The profiles installed with the executable (<prefix>/share/rehablink;
  // in the build tree build/share/rehablink, a copy of deploy/dds/).
  if (std::string installed = installed_data_file("rehab_profiles.xml"); !installed.empty()) return installed;
  return "/etc/rehablink/rehab_profiles.xml";
}

std::string partition::device(const std::string& device_id) { return "device/" + device_id; }

std::string partition::device_of(const std::vector<std::string>& partitions) {
  static const std::string prefix = "device/";
  if (partitions.size() != 1) return {};
  const std::string& p = partitions.front();
  if (p.size() <= prefix.size() || p.compare(0, prefix.size(), prefix) != 0) return {};
  std::string id = p.substr(prefix.size());
  // A pattern names no single device (DDS partition wildcards).
  if (id.find_first_of("*?[]\\") != std::string::npos) return {};
  return id;
}

Status partition::check_device_id(const std::string& device_id) {
  const bool ok = contract::id_length_ok(device_id, contract::kDeviceIdMaxLength) &&
                  std::all_of(device_id.begin(), device_id.end(), [](unsigned char c) {
                    return std::isalnum(c) != 0 || c == '.' || c == '_' || c == '-';
                  });
  if (!ok) return error("device id '" + device_id + "' must be 1-32 of [A-Za-z0-9._-] (it names the DDS partition device/<id>)");
  return {};
}

namespace detail {
void WriterDirectory::on_publisher_discovery(fdds::DomainParticipant* /*participant*/,
                                             eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) {
  using S = eprosima::fastrtps::rtps::WriterDiscoveryInfo;
  if (info.status == S::REMOVED_WRITER) {
    // Kept on purpose: samples of a writer that just left may still be in
    // a reader's history. GUIDs are not reused, so the map only grows by
    // one short entry per remote writer ever seen.
    return;
  }
  learn(info.info.guid(), info.info.m_qos.m_partition.names());
}

void WriterDirectory::learn(const eprosima::fastrtps::rtps::GUID_t& writer, std::vector<std::string> partitions) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    device_[writer] = partition::device_of(partitions);
  }
  learned_.notify_all();
}

void MatchedReaders::on_publication_matched(fdds::DataWriter*, const fdds::PublicationMatchedStatus& info) {
  eprosima::fastrtps::rtps::GUID_t reader;
  eprosima::fastrtps::rtps::iHandle2GUID(reader, info.last_subscription_handle);
  std::lock_guard<std::mutex> lock(mu_);
  // The change is 0 when get_publication_matched_status() ran between the
  // match and this call (it resets the counts); the count still tells.
  const bool matched = info.current_count_change != 0
                           ? info.current_count_change > 0
                           : static_cast<std::size_t>(info.current_count) > readers_.size();
  if (matched) readers_.insert(reader);
  else readers_.erase(reader);
}

bool MatchedReaders::has_participant(const eprosima::fastrtps::rtps::GuidPrefix_t& participant) const {
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& r : readers_)
    if (r.guidPrefix == participant) return true;
  return false;
}

std::string WriterDirectory::device_of(const eprosima::fastrtps::rtps::InstanceHandle_t& writer,
                                       std::chrono::milliseconds wait) {
  eprosima::fastrtps::rtps::GUID_t guid;
  eprosima::fastrtps::rtps::iHandle2GUID(guid, writer);
  std::unique_lock<std::mutex> lock(mu_);
  auto it = device_.find(guid);
  if (it != device_.end()) return it->second;
  if (given_up_.count(guid) != 0) return {};
  if (learned_.wait_for(lock, wait, [&] { return device_.count(guid) != 0; })) return device_[guid];
  given_up_.insert(guid);
  return {};
}
std::string WriterDirectory::known_device(const eprosima::fastrtps::rtps::GUID_t& writer) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = device_.find(writer);
  return it == device_.end() ? std::string() : it->second;
}

void MatchedWriters::on_subscription_matched(fdds::DataReader*, const fdds::SubscriptionMatchedStatus& info) {
  eprosima::fastrtps::rtps::GUID_t writer;
  eprosima::fastrtps::rtps::iHandle2GUID(writer, info.last_publication_handle);
  std::lock_guard<std::mutex> lock(mu_);
  // As MatchedReaders: a change of 0 means the counts were read meanwhile.
  const bool matched = info.current_count_change != 0
                           ? info.current_count_change > 0
                           : static_cast<std::size_t>(info.current_count) > writers_.size();
  if (matched) writers_.insert(writer);
  else writers_.erase(writer);
}

std::vector<eprosima::fastrtps::rtps::GUID_t> MatchedWriters::writers() const {
  std::lock_guard<std::mutex> lock(mu_);
  return {writers_.begin(), writers_.end()};
}
}  // namespace detail

eprosima::fastrtps::rtps::GuidPrefix_t participant_of(const fdds::SampleInfo& info) {
  eprosima::fastrtps::rtps::GUID_t writer;
  eprosima::fastrtps::rtps::iHandle2GUID(writer, info.publication_handle);
  return writer.guidPrefix;
}

namespace {

std::string env(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? std::string() : std::string(v);
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

Result<bool> env_flag(const char* name) {
  const std::string v = lower(env(name));
  if (v.empty() || v == "0" || v == "false" || v == "no" || v == "off") return false;
  if (v == "1" || v == "true" || v == "yes" || v == "on") return true;
  return error(std::string(name) + " must be 1/0 (true/false, yes/no, on/off), got '" + env(name) + "'");
}

Result<int> parse_int(const std::string& what, const std::string& text, int lo, int hi) {
  int v = 0;
  std::size_t used = 0;
  try {
    v = std::stoi(text, &used);
  } catch (...) {
    used = 0;
  }
  if (used != text.size() || text.empty() || v < lo || v > hi)
    return error(what + " must be a whole number in " + std::to_string(lo) + ".." + std::to_string(hi) + ", got '" +
                 text + "'");
  return v;
}

// Loading the same file twice makes Fast DDS warn about duplicate profiles;
// load each file once per process.
Status load_profiles_once(const std::string& file) {
  static std::mutex m;
  static std::map<std::string, bool> loaded;
  std::lock_guard<std::mutex> lock(m);
  if (loaded.count(file) != 0u) return {};
  if (!std::filesystem::exists(file)) return error("DDS profiles file not found: " + file);
  if (fdds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(file) != RC::RETCODE_OK)
    return error("DDS profiles file cannot be parsed: " + file);
  loaded[file] = true;
  return {};
}

using Properties = eprosima::fastrtps::rtps::PropertySeq;

const std::string* find_property(const fdds::DomainParticipantQos& q, const std::string& name) {
  for (const auto& p : q.properties().properties())
    if (p.name() == name) return &p.value();
  return nullptr;
}

void set_property(fdds::DomainParticipantQos& q, const std::string& name, const std::string& value) {
  for (auto& p : q.properties().properties())
    if (p.name() == name) {
      p.value() = value;
      return;
    }
  q.properties().properties().emplace_back(name, value);
}

// ---------------------------------------------------------------- security

constexpr const char* kAuthPrefix = "dds.sec.auth.builtin.PKI-DH.";
constexpr const char* kAccessPrefix = "dds.sec.access.builtin.Access-Permissions.";

struct SecurityFile {
  const char* what;          // for messages
  const char* file_name;     // name inside a rehab-pki bundle
  const char* env_name;      // per-file environment variable
  std::string SecurityFiles::*field;
  std::string property;      // Fast DDS property
};

const std::vector<SecurityFile>& security_files() {
  static const std::vector<SecurityFile> files = {
      {"identity CA", "identity_ca.pem", "REHAB_DDS_IDENTITY_CA", &SecurityFiles::identity_ca,
       std::string(kAuthPrefix) + "identity_ca"},
      {"identity certificate", "cert.pem", "REHAB_DDS_CERTIFICATE", &SecurityFiles::certificate,
       std::string(kAuthPrefix) + "identity_certificate"},
      {"private key", "key.pem", "REHAB_DDS_PRIVATE_KEY", &SecurityFiles::private_key,
       std::string(kAuthPrefix) + "private_key"},
      {"permissions CA", "permissions_ca.pem", "REHAB_DDS_PERMISSIONS_CA", &SecurityFiles::permissions_ca,
       std::string(kAccessPrefix) + "permissions_ca"},
      {"governance", "governance.p7s", "REHAB_DDS_GOVERNANCE", &SecurityFiles::governance,
       std::string(kAccessPrefix) + "governance"},
      {"permissions", "permissions.p7s", "REHAB_DDS_PERMISSIONS", &SecurityFiles::permissions,
       std::string(kAccessPrefix) + "permissions"},
  };
  return files;
}

std::string strip_file_uri(const std::string& s) { return s.rfind("file://", 0) == 0 ? s.substr(7) : s; }

struct SecurityPlan {
  bool enabled = false;
  std::string required_by;     // why security is mandatory ("" when only configured)
  SecurityFiles files;         // resolved absolute paths
};

// Which of the sources configures security, and every file's path. A file
// given by any source counts as "configured"; then all six must be present.
Result<SecurityPlan> plan_security(const ParticipantOptions& opt, const fdds::DomainParticipantQos& profile_qos) {
  SecurityPlan plan;
  auto env_required = env_flag("REHAB_DDS_REQUIRE_SECURITY");
  if (!env_required) return tl::unexpected(env_required.error());
  const std::string* profile_flag = find_property(profile_qos, "rehab.security");
  if (profile_flag != nullptr && *profile_flag != "required")
    return error("DDS participant profile '" + opt.profile + "': property rehab.security must be 'required', got '" +
                 *profile_flag + "'");
  if (opt.require_security)
    plan.required_by = "the service (require_security)";
  else if (*env_required)
    plan.required_by = "REHAB_DDS_REQUIRE_SECURITY";
  else if (profile_flag != nullptr)
    plan.required_by = "profile '" + opt.profile + "' (rehab.security=required)";

  const std::string env_dir = env("REHAB_DDS_SECURITY_DIR");
  bool configured = false;
  std::vector<std::string> missing;
  for (const auto& f : security_files()) {
    std::string path = opt.security.*f.field;
    std::string source = "ParticipantOptions";
    if (path.empty() && !opt.security.directory.empty()) {
      path = (std::filesystem::path(opt.security.directory) / f.file_name).string();
      source = "security directory " + opt.security.directory;
    }
    if (path.empty() && !env(f.env_name).empty()) {
      path = env(f.env_name);
      source = f.env_name;
    }
    if (path.empty() && !env_dir.empty()) {
      path = (std::filesystem::path(env_dir) / f.file_name).string();
      source = "REHAB_DDS_SECURITY_DIR=" + env_dir;
    }
    if (path.empty()) {
      if (const std::string* p = find_property(profile_qos, f.property); p != nullptr && !p->empty()) {
        if (p->rfind("file://", 0) != 0)
          return error("DDS profile '" + opt.profile + "': " + f.property + " must be a file:// URI, got '" + *p + "'");
        path = strip_file_uri(*p);
        source = "profile '" + opt.profile + "'";
      }
    }
    if (path.empty()) {
      missing.push_back(std::string(f.what) + " (" + f.file_name + " or " + f.env_name + ")");
      continue;
    }
    configured = true;
    std::error_code ec;
    const auto abs = std::filesystem::absolute(path, ec);
    if (ec || !std::filesystem::is_regular_file(abs, ec) || !std::ifstream(abs).good())
      return error("DDS-Security " + std::string(f.what) + " not readable: " + path + " (from " + source + ")");
    plan.files.*f.field = abs.lexically_normal().string();
  }
  // Plugins named in the profile without files also count as configuration.
  for (const char* p : {"dds.sec.auth.plugin", "dds.sec.access.plugin", "dds.sec.crypto.plugin"})
    if (find_property(profile_qos, p) != nullptr) configured = true;

  if (!configured && plan.required_by.empty()) return plan;  // an open participant, as asked
  if (!configured)
    return error("DDS-Security is required by " + plan.required_by +
                 " but no security files are configured: set REHAB_DDS_SECURITY_DIR to a rehab-pki bundle "
                 "(deploy/security/rehab-pki identity ...) or pass ParticipantOptions::security");
  if (!missing.empty()) {
    std::string list;
    for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
    return error("DDS-Security is " + std::string(plan.required_by.empty() ? "configured" : "required by " + plan.required_by) +
                 " but these files are not: " + list);
  }
  plan.enabled = true;
  return plan;
}

// Fast DDS without DDS-Security ignores the dds.sec.* properties and creates
// an open participant. Ask it once: a participant whose authentication
// plugin has no identity CA must fail to be created; if it is created, the
// library would ignore our security too.
bool library_enforces_security() {
  static const bool enforced = [] {
#if !HAVE_SECURITY
    return false;
#else
    // Test hook: behave as a Fast DDS build without security (only ever
    // makes secure participants fail, never weakens them).
    if (!env("REHAB_DDS_TEST_ASSUME_NO_SECURITY").empty()) return false;
    auto* factory = fdds::DomainParticipantFactory::get_instance();
    fdds::DomainParticipantQos q = fdds::PARTICIPANT_QOS_DEFAULT;
    q.name("rehab-security-probe");
    // No network: a loopback-only UDP transport and no peers, so even a
    // library that ignored security would announce nothing beyond 127.0.0.1.
    q.transport().use_builtin_transports = false;
    auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
    udp->interfaceWhiteList.emplace_back("127.0.0.1");
    q.transport().user_transports.push_back(udp);
    q.wire_protocol().builtin.initialPeersList.clear();
    set_property(q, "dds.sec.auth.plugin", "builtin.PKI-DH");
    set_property(q, std::string(kAuthPrefix) + "identity_ca", "file:///nonexistent/rehab-security-probe.pem");
    // The expected failure is logged by Fast DDS as errors; they are not
    // errors of the service, so Fast DDS's log is muted for the probe.
    fdds::Log::Flush();
    fdds::Log::SetCategoryFilter(std::regex("(?!)"));
    fdds::DomainParticipant* p = factory->create_participant(0, q);
    fdds::Log::Flush();
    fdds::Log::SetCategoryFilter(std::regex(""));
    if (p == nullptr) return true;
    factory->delete_participant(p);
    return false;
#endif
  }();
  return enforced;
}

void apply_security(fdds::DomainParticipantQos& q, const SecurityPlan& plan) {
  set_property(q, "dds.sec.auth.plugin", "builtin.PKI-DH");
  set_property(q, "dds.sec.access.plugin", "builtin.Access-Permissions");
  set_property(q, "dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
  for (const auto& f : security_files()) set_property(q, f.property, "file://" + plan.files.*f.field);
}

// Parses "YYYY-MM-DDTHH:MM:SS" (UTC) after `tag` in text.
bool find_utc(const std::string& text, const std::string& tag, std::time_t& out, std::string& raw) {
  const auto b = text.find("<" + tag + ">");
  if (b == std::string::npos) return false;
  const auto s = b + tag.size() + 2;
  const auto e = text.find("</" + tag + ">", s);
  if (e == std::string::npos) return false;
  raw = text.substr(s, e - s);
  std::tm tm{};
  std::istringstream in(raw);
  in >> std::get_time(&tm, "%Y-%m-%dT%H:%M:%S");
  if (in.fail()) return false;
  out = timegm(&tm);
  return true;
}

std::string utc_of(const ASN1_TIME* t) {
  std::tm tm{};
  if (t == nullptr || ASN1_TIME_to_tm(t, &tm) != 1) return "?";
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  return buf;
}

// The CRL that rehab-pki appends to the identity CA file: Fast DDS 2.9.1
// then checks every certificate against it, its own included, and refuses
// all of them once the CRL is past its nextUpdate.
std::string diagnose_crl(const SecurityFiles& f) {
  std::string hints;
  BIO* in = BIO_new_file(f.identity_ca.c_str(), "r");
  if (in == nullptr) return hints;
  STACK_OF(X509_INFO)* infos = PEM_X509_INFO_read_bio(in, nullptr, nullptr, nullptr);
  BIO_free(in);
  if (infos == nullptr) return hints;
  X509* cert = nullptr;
  if (BIO* c = BIO_new_file(f.certificate.c_str(), "r")) {
    cert = PEM_read_bio_X509(c, nullptr, nullptr, nullptr);
    BIO_free(c);
  }
  for (int i = 0; i < sk_X509_INFO_num(infos); ++i) {
    X509_CRL* crl = sk_X509_INFO_value(infos, i)->crl;
    if (crl == nullptr) continue;
    const ASN1_TIME* next = X509_CRL_get0_nextUpdate(crl);
    if (next != nullptr && X509_cmp_current_time(next) <= 0)
      hints += "; the CRL in " + f.identity_ca + " lapsed at " + utc_of(next) +
               " UTC (renew it: rehab-pki crl --renew, then copy identity_ca.pem)";
    X509_REVOKED* revoked = nullptr;
    if (cert != nullptr && X509_CRL_get0_by_cert(crl, &revoked, cert) == 1)
      hints += "; this certificate is revoked (CRL in " + f.identity_ca + ")";
  }
  X509_free(cert);
  sk_X509_INFO_pop_free(infos, X509_INFO_free);
  return hints;
}

// Why a secure participant may have been refused; Fast DDS logs the detail.
std::string diagnose_security_failure(const SecurityPlan& plan) {
  std::string hints;
  std::ifstream in(plan.files.permissions);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  std::time_t nb = 0, na = 0;
  std::string rb, ra;
  const std::time_t now = std::time(nullptr);
  if (find_utc(text, "not_after", na, ra) && na < now) hints += "; the permissions expired at " + ra + " UTC";
  if (find_utc(text, "not_before", nb, rb) && nb > now) hints += "; the permissions are not valid before " + rb + " UTC";
  hints += diagnose_crl(plan.files);
  return "DDS-Security refused this identity (certificate not issued by the identity CA or revoked by its CRL, "
         "the CRL lapsed, permissions or governance "
         "not signed by the permissions CA or modified after signing, permissions not valid now, or no grant for "
         "the certificate's subject; Fast DDS logs the detail)" +
         hints + ". Files: certificate " + plan.files.certificate + ", permissions " + plan.files.permissions +
         ", governance " + plan.files.governance;
}

// ---------------------------------------------------------------- transports

bool has_tcp(const fdds::DomainParticipantQos& q) {
  for (const auto& t : q.transport().user_transports)
    if (std::dynamic_pointer_cast<eprosima::fastdds::rtps::TCPv4TransportDescriptor>(t)) return true;
  return false;
}

struct HostPort {
  std::string host;  // IPv4 address
  int port = 0;      // 0: none given
};

// "HOST[:PORT]" with HOST an IPv4 address or a name resolved now.
Result<HostPort> parse_host_port(const std::string& source, const std::string& text, bool port_required) {
  HostPort hp;
  hp.host = text;
  if (const auto colon = text.rfind(':'); colon != std::string::npos) {
    auto port = parse_int(source + " port", text.substr(colon + 1), 1, 65535);
    if (!port) return tl::unexpected(port.error());
    hp.port = *port;
    hp.host = text.substr(0, colon);
  } else if (port_required) {
    return error(source + ": '" + text + "' needs a port (HOST:PORT)");
  }
  if (hp.host.empty()) return error(source + ": '" + text + "' has no host");
  if (!IPLocator::isIPv4(hp.host)) {
    const auto resolved = IPLocator::resolveNameDNS(hp.host);
    if (resolved.first.empty()) return error(source + ": cannot resolve '" + hp.host + "' to an IPv4 address");
    hp.host = *resolved.first.begin();
  }
  return hp;
}

// Discovery servers from "[PREFIX@]HOST:PORT[;...]".
Status apply_discovery_servers(fdds::DomainParticipantQos& q, const ParticipantOptions& opt) {
  auto& dc = q.wire_protocol().builtin.discovery_config;
  using eprosima::fastrtps::rtps::DiscoveryProtocol_t;
  if (dc.discoveryProtocol != DiscoveryProtocol_t::CLIENT && dc.discoveryProtocol != DiscoveryProtocol_t::SUPER_CLIENT)
    return {};
  std::string spec = opt.discovery_server;
  std::string source = "ParticipantOptions::discovery_server";
  if (spec.empty()) {
    spec = env("REHAB_DISCOVERY_SERVER");
    source = "REHAB_DISCOVERY_SERVER";
  }
  if (spec.empty()) {
    if (dc.m_DiscoveryServers.empty())
      return error("DDS participant profile '" + opt.profile +
                   "' is a discovery client but names no server: set REHAB_DISCOVERY_SERVER=[PREFIX@]HOST:PORT");
    return {};
  }
  const bool tcp = has_tcp(q);
  eprosima::fastdds::rtps::RemoteServerList_t servers;
  std::stringstream list(spec);
  std::string item;
  while (std::getline(list, item, ';')) {
    if (item.empty()) continue;
    eprosima::fastdds::rtps::RemoteServerAttributes server;
    std::string prefix = eprosima::fastdds::rtps::DEFAULT_ROS2_SERVER_GUIDPREFIX;
    std::string address = item;
    if (const auto at = item.find('@'); at != std::string::npos) {
      prefix = item.substr(0, at);
      address = item.substr(at + 1);
    }
    // 12 two-digit hex bytes separated by dots.
    bool prefix_ok = prefix.size() == 35;
    for (std::size_t i = 0; prefix_ok && i < prefix.size(); ++i)
      prefix_ok = (i % 3 == 2) ? prefix[i] == '.' : std::isxdigit(static_cast<unsigned char>(prefix[i])) != 0;
    if (!prefix_ok || !server.ReadguidPrefix(prefix.c_str()))
      return error(source + ": GUID prefix '" + prefix + "' is not 12 hex bytes like 44.53.00.5f.45.50.52.4f.53.49.4d.41");
    auto hp = parse_host_port(source, address, true);
    if (!hp) return tl::unexpected(hp.error());
    const std::string host = hp->host;
    const int port_number = hp->port;
    Locator_t loc;
    loc.kind = tcp ? LOCATOR_KIND_TCPv4 : LOCATOR_KIND_UDPv4;
    IPLocator::setIPv4(loc, host);
    if (tcp) {
      // Clients connect to the physical (TCP) port; RTPS addresses the
      // server's metatraffic by the logical port, the same number by our convention.
      IPLocator::setPhysicalPort(loc, static_cast<uint16_t>(port_number));
      IPLocator::setLogicalPort(loc, static_cast<uint16_t>(port_number));
    } else {
      loc.port = static_cast<uint32_t>(port_number);
    }
    server.metatrafficUnicastLocatorList.push_back(loc);
    servers.push_back(server);
  }
  if (servers.empty()) return error(source + " names no server");
  dc.m_DiscoveryServers = servers;
  return {};
}

// Initial peers from "HOST[:PORT][;...]".
Status apply_peers(fdds::DomainParticipantQos& q, const ParticipantOptions& opt) {
  std::string spec = opt.peers;
  std::string source = "ParticipantOptions::peers";
  if (spec.empty()) {
    spec = env("REHAB_DDS_PEERS");
    source = "REHAB_DDS_PEERS";
  }
  if (spec.empty()) return {};
  const bool tcp = has_tcp(q);
  eprosima::fastrtps::rtps::LocatorList_t peers;
  std::stringstream list(spec);
  std::string item;
  while (std::getline(list, item, ';')) {
    if (item.empty()) continue;
    auto hp = parse_host_port(source, item, tcp);
    if (!hp) return tl::unexpected(hp.error());
    Locator_t loc;
    loc.kind = tcp ? LOCATOR_KIND_TCPv4 : LOCATOR_KIND_UDPv4;
    IPLocator::setIPv4(loc, hp->host);
    if (tcp)
      IPLocator::setPhysicalPort(loc, static_cast<uint16_t>(hp->port));  // logical port: Fast DDS fills the range
    else
      loc.port = static_cast<uint32_t>(hp->port);
    peers.push_back(loc);
  }
  if (peers.empty()) return error(source + " names no peer");
  q.wire_protocol().builtin.initialPeersList = peers;
  return {};
}

// Listening port and WAN address of the profile's TCPv4 transport. The
// descriptors are shared with the profile manager: replace, never modify.
Status apply_tcp(fdds::DomainParticipantQos& q, const ParticipantOptions& opt) {
  int port = opt.tcp_listening_port;
  if (port < 0 || port > 65535) return error("tcp_listening_port must lie in 0..65535, got " + std::to_string(port));
  if (port == 0 && !env("REHAB_DDS_TCP_PORT").empty()) {
    auto p = parse_int("REHAB_DDS_TCP_PORT", env("REHAB_DDS_TCP_PORT"), 1, 65535);
    if (!p) return tl::unexpected(p.error());
    port = *p;
  }
  std::string wan = opt.tcp_wan_address.empty() ? env("REHAB_DDS_TCP_WAN_ADDRESS") : opt.tcp_wan_address;
  if (port == 0 && wan.empty()) return {};
  if (!wan.empty() && !IPLocator::isIPv4(wan))
    return error("TCP WAN address must be an IPv4 address, got '" + wan + "'");
  bool found = false;
  for (auto& t : q.transport().user_transports) {
    auto tcp = std::dynamic_pointer_cast<eprosima::fastdds::rtps::TCPv4TransportDescriptor>(t);
    if (!tcp) continue;
    auto copy = std::make_shared<eprosima::fastdds::rtps::TCPv4TransportDescriptor>(*tcp);
    if (port != 0) copy->listening_ports = {static_cast<uint16_t>(port)};
    if (!wan.empty()) copy->set_WAN_address(wan);
    t = copy;
    found = true;
  }
  if (!found)
    return error("a TCP listening port or WAN address is set (REHAB_DDS_TCP_PORT / REHAB_DDS_TCP_WAN_ADDRESS) but profile '" +
                 opt.profile + "' has no TCPv4 transport");
  return {};
}

}  // namespace

namespace detail {
bool wait_until(const std::function<bool()>& pred, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!pred()) {
    if (std::chrono::steady_clock::now() >= end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}
}  // namespace detail

Result<ParticipantOptions> options_from_environment(ParticipantOptions base) {
  if (auto v = env("REHAB_DDS_PROFILE"); !v.empty()) base.profile = v;
  if (auto v = env("REHAB_DDS_PROFILES"); !v.empty()) base.profiles_file = v;
  if (auto v = env("REHAB_DDS_PARTICIPANT_NAME"); !v.empty()) base.name = v;
  if (auto v = env("REHAB_DDS_DOMAIN"); !v.empty()) {
    auto d = parse_int("REHAB_DDS_DOMAIN", v, 0, 232);
    if (!d) return tl::unexpected(d.error());
    base.domain_id = *d;
  }
  return base;
}

Result<std::unique_ptr<Participant>> Participant::create(const ParticipantOptions& opt) {
  if (opt.domain_id < 0 || opt.domain_id > 232)
    return error("DDS domain id must lie in 0..232, got " + std::to_string(opt.domain_id));
  install_fastdds_log();  // bounded Fast DDS log, wedged-transport detection (fastdds_log.hpp)
  const std::string file = opt.profiles_file.empty() ? default_profiles_file() : opt.profiles_file;
  if (auto ok = load_profiles_once(file); !ok) return tl::unexpected(ok.error());

  auto* factory = fdds::DomainParticipantFactory::get_instance();
  fdds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(opt.profile, qos) != RC::RETCODE_OK)
    return error("DDS participant profile '" + opt.profile + "' not found in " + file);
  if (!opt.name.empty()) qos.name(opt.name);

  auto plan = plan_security(opt, qos);
  if (!plan) return tl::unexpected(plan.error());
  if (plan->enabled) {
    if (!library_enforces_security())
      return error("DDS-Security is " +
                   std::string(plan->required_by.empty() ? "configured" : "required by " + plan->required_by) +
                   " but this Fast DDS library does not enforce it (built without DDS-Security): refusing to run "
                   "open");
    apply_security(qos, *plan);
  }
  if (auto ok = apply_discovery_servers(qos, opt); !ok) return tl::unexpected(ok.error());
  if (auto ok = apply_peers(qos, opt); !ok) return tl::unexpected(ok.error());
  if (auto ok = apply_tcp(qos, opt); !ok) return tl::unexpected(ok.error());

  std::unique_ptr<Participant> p(new Participant());
  p->profiles_file_ = file;
  p->secure_ = plan->enabled;
  // The listener only records discovered writers' partitions (no status callbacks).
  p->participant_ = factory->create_participant(static_cast<fdds::DomainId_t>(opt.domain_id), qos, p->writers_.get(),
                                                fdds::StatusMask::none());
  if (p->participant_ == nullptr) {
    if (plan->enabled)
      return error("cannot create secure DDS participant (profile " + opt.profile + "): " +
                   diagnose_security_failure(*plan));
    return error("cannot create DDS participant (profile " + opt.profile + ")");
  }
  p->publisher_ = p->participant_->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
  p->subscriber_ = p->participant_->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
  if (p->publisher_ == nullptr || p->subscriber_ == nullptr) return error("cannot create DDS publisher/subscriber");
  return p;
}

namespace {
Status check_partitions(const EndpointOptions& where) {
  for (const auto& name : where.partitions)
    if (name.empty()) return error("DDS partition names must not be empty");
  return {};
}
}  // namespace

Result<fdds::Publisher*> Participant::publisher_for(const EndpointOptions& where) {
  if (where.partitions.empty()) return publisher_;
  if (auto ok = check_partitions(where); !ok) return tl::unexpected(ok.error());
  fdds::PublisherQos q = fdds::PUBLISHER_QOS_DEFAULT;
  for (const auto& name : where.partitions) q.partition().push_back(name.c_str());
  fdds::Publisher* pub = participant_->create_publisher(q);
  if (pub == nullptr) return error("cannot create DDS publisher for the given partitions");
  return pub;
}

Result<fdds::Subscriber*> Participant::subscriber_for(const EndpointOptions& where) {
  if (where.partitions.empty()) return subscriber_;
  if (auto ok = check_partitions(where); !ok) return tl::unexpected(ok.error());
  fdds::SubscriberQos q = fdds::SUBSCRIBER_QOS_DEFAULT;
  for (const auto& name : where.partitions) q.partition().push_back(name.c_str());
  fdds::Subscriber* sub = participant_->create_subscriber(q);
  if (sub == nullptr) return error("cannot create DDS subscriber for the given partitions");
  return sub;
}

std::string Participant::refused_hint() const {
  if (secure_)
    return "refused by this identity's DDS-Security permissions for the topic and partitions, or the endpoint "
           "profile is not in " +
           profiles_file_;
  return "is it in " + profiles_file_ + "?";
}

Participant::~Participant() {
  if (participant_ == nullptr) return;
  {
    // Fast DDS joins its transport threads here; a wedged TCP receive thread
    // (fastdds_log.hpp) never ends, so the teardown is bounded.
    TeardownDeadline deadline(kTeardownLimit, "DDS participant teardown", kExitTransportFault);
    // Endpoints the caller forgot are deleted here too (they must not outlive us).
    participant_->delete_contained_entities();
    fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
  }
  // A service stopped by a transport fault says so to its supervisor.
  if (transport_wedged()) ::_exit(kExitTransportFault);
}

}  // namespace rehab::dds
