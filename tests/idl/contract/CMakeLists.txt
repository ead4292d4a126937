rehab_test(test_contract_catalogue SOURCES test_catalogue.cpp LIBS rehab::contract)
rehab_test(test_contract_language SOURCES test_language.cpp LIBS rehab::contract LABELS unit)
