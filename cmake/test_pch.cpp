// The target that builds the precompiled GoogleTest header every rehab_test
// reuses (cmake/RehabOptions.cmake). Never run.
int main() { return 0; }
