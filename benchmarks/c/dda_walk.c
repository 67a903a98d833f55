/* The plain walk of count_ray_traversals (core/raycast/counting.py, _walk_free) in C, for bench_raycast.py's
 * reference row: the same loop over per-ray states that the numba walk-only row walks (the per-ray set-up done
 * beforehand), so the two rows compare the walk loops alone.
 *
 * states_i: (m, 5) int64, per ray: flat start voxel, moves per x/y/z step, steps; states_d: (m, 6) float64,
 * per ray: next boundary parameters tx, ty, tz and spacings dtx, dty, dtz. Adds a pass per step to passes.
 * Returns the steps walked.
 */
#include <stdint.h>

int64_t dda_walk(const int64_t *states_i, const double *states_d, int64_t m, int32_t *passes) {
    int64_t steps = 0;
    for (int64_t r = 0; r < m; r++) {
        const int64_t *si = states_i + 5 * r;
        const double *sd = states_d + 6 * r;
        int64_t v = si[0], mx = si[1], my = si[2], mz = si[3], n = si[4];
        double tx = sd[0], ty = sd[1], tz = sd[2], dx = sd[3], dy = sd[4], dz = sd[5];
        for (int64_t k = 0; k < n; k++) {
            passes[v]++;
            if (tx < ty) {
                if (tx < tz) { v += mx; tx += dx; continue; }
            } else if (ty < tz) { v += my; ty += dy; continue; }
            v += mz; tz += dz;
        }
        steps += n;
    }
    return steps;
}
