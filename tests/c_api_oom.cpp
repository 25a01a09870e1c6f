// Out of memory through the C API is status 4 with a message, not a crash: run under a
// virtual-memory limit (tests/CMakeLists.txt) with a scene too large for it.
//   c_api_oom SCENE
#include "ulsph/ulsph.h"

#include <cstdio>
#include <cstring>

int main(int argc, char** argv) {
    if (argc < 2) return 2;
    const char* overrides[] = {"discretization.spacing=0.011", "output.frames=false"};
    ulsph_solver* s = ulsph_create_from_scene(argv[1], overrides, 2, 1);
    const char* message = ulsph_last_error();
    std::printf("status %d: %s\n", ulsph_last_status(), message);
    const bool ok = s == nullptr && ulsph_last_status() == 4 && std::strstr(message, "out of memory") != nullptr;
    ulsph_destroy(s);
    return ok ? 0 : 1;
}
