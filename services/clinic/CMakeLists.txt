# rehab-clinic: the clinic-side prescription manager (DDS + HTTP API + web
# console). Its logic is in clinic/ (service, api, web, dds).
rehab_executable(rehab-clinic
  SOURCES main.cpp
  LIBS rehab::clinic_http rehab::clinic_dds rehab::stores rehab::prescription_pg rehab::http_boundary rehab::http_server rehab::version rehab::device_watchdog rehab::cli CLI11::CLI11
       tomlplusplus::tomlplusplus)
