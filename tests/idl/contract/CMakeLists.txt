rehab_test(test_contract_catalogue SOURCES test_catalogue.cpp LIBS rehab::contract)
