# rehab::contract: the DDS-free part of the contract between the clinic and
# the device (docs/architecture.md, "One vocabulary"): device models and
# axes, id bounds and session identity, the C++ mirror of the IDL enums and
# the exercise catalogue. Depends on nothing but the standard library, so the
# device's real-time code and the clinic's validation both link it; idl/
# checks it against the generated types (idl/contract_check.cpp).
rehab_library(contract SOURCES catalogue.cpp language.cpp)
