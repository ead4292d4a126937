// The dummy targets that build the precompiled headers the project's targets
// reuse (cmake/RehabPch.cmake). Never run.
int main() { return 0; }
