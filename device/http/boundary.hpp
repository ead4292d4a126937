#pragma once
// Helpers for the HTTP boundary of the services (rehab-clinic's API and
// page, rehab-display's page and API), independent of the HTTP library:
// response text that any request bytes may go into, the JSON media type,
// the Host allow-list (DNS rebinding) and static files that must stay
// inside their directory.
//
// Thread safety: free functions without state; a HostAllowList is
// immutable once made and may be read from any thread.
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace rehab::http {

// The JSON text of `j`, never throwing on bytes that are not UTF-8 (a path,
// query or header echoed into a message): each ill-formed subpart becomes
// U+FFFD (utf8::sanitize, device/core/utf8.hpp). Every response body built
// from request data goes through this.
std::string json_text(const nlohmann::json& j);

// True for "application/json", optionally with "; charset=utf-8" (any case,
// spaces around ';' and '=' allowed, the value may be quoted). Anything else
// (application/json-patch+json, multipart/form-data, a second parameter,
// another charset) is not a JSON body of ours.
bool is_json_media_type(std::string_view content_type);

// The Host header values a server answers (anything else: 421), against a
// web page of another site that resolves its own name to this machine (DNS
// rebinding) and so would read the API as same-origin.
// Allowed: the listen address with the port; when the listen address is
// loopback or a wildcard (0.0.0.0, ::), also localhost, 127.0.0.1 and
// [::1] with the port; each
// configured name, either as "name" (any port or none: a TLS proxy in front
// sends its own) or as "name:port" (that port only). Names compare without
// case. Without a port the port counts as 80.
class HostAllowList {
 public:
  HostAllowList(const std::string& listen_address, int port, std::vector<std::string> names = {});
  bool allows(std::string_view host_header) const;
  // "127.0.0.1:8470, localhost:8470, ..." for messages and logs.
  std::string describe() const;

 private:
  struct Entry {
    std::string host;  // lower case, IPv6 without brackets
    int port = -1;     // -1: any port
  };
  std::vector<Entry> entries_;
};

// "clinic.example" / "clinic.example:443" / "[::1]:8470" as given to
// --allowed-host: empty if acceptable, else what is wrong with it.
std::string check_host_name(std::string_view name);

// A file of a static web directory for a request.
struct StaticFile {
  int status = 404;                 // 200 found; 400 refused request; 404 no such file
  std::filesystem::path file;       // canonical path (status 200)
  std::string reason;               // for 400/404
};

// Resolves a request for a static file under `root` (a canonical directory).
// `target` is the raw request target as sent (percent-encoded), `path` its
// decoded path. Refused (400): encoded separators (%2F, %5C) or NUL (%00) in
// the target, a backslash, NUL or control character in the path, a path
// that does not start with exactly one '/', empty, "." or ".." segments. The
// canonical file (symbolic links resolved) must lie strictly under `root`
// and be a regular file, else 404. "/" is root/index.html. Nothing is read.
StaticFile resolve_static_file(const std::filesystem::path& root, std::string_view target, std::string_view path);

// A Set-Cookie value with the attributes a session cookie must carry:
// HttpOnly and SameSite=Strict always, Secure when the connection is TLS
// (on plain loopback HTTP a browser would drop a Secure cookie). Attributes
// already there are kept, none is repeated. The clinic issues no cookie
// today (its token travels as Authorization: Bearer); every Set-Cookie a
// route might add passes through this.
std::string session_cookie(std::string_view set_cookie, bool tls);

}  // namespace rehab::http
