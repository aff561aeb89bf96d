/*
 * Fusion of one projected frame into a window of a fused map: the compiled core of
 * riskaware_nav.maps.fusion (the rules are documented there).
 *
 * Plain C99 without the Python C API, loaded with ctypes. The frame is a rows x cols window,
 * per cell four floats (label, cost, uncertainty, seen: > 0 where the frame sees the cell) at
 * `frame`, `row_stride` and `pixel_stride` floats apart. The map's layers are pointers to the
 * window's first cell, rows `stride` cells apart (the map's width). The bayesian state holds,
 * per cell, `state_width` floats: `classes` votes, then the sums of w, w*L and w*(V^2 + L^2);
 * it is read ahead of the update (a cell's update waits on memory otherwise).
 */
#include <math.h>
#include <stdint.h>

#define UNKNOWN 255
#define LATEST 0
#define MIN_UNCERTAINTY 1
#define BAYESIAN 2
#define AHEAD 16 /* cells of the bayesian state fetched ahead of their update */
#if defined(__GNUC__)
#define PREFETCH(address) __builtin_prefetch((address), 1)
#else
#define PREFETCH(address) ((void)0)
#endif

int64_t ra_fuse(int32_t rule, int32_t rows, int32_t cols, int64_t stride, int32_t classes,
                const float *frame, int64_t row_stride, int64_t pixel_stride,
                const float *class_costs, uint8_t *map_labels,
                float *map_cost, float *map_uncertainty, float *state, int64_t state_width) {
  int64_t updated = 0;
  for (int32_t r = 0; r < rows; ++r) {
    const int64_t out = (int64_t)r * stride;
    for (int32_t c = 0; c < cols; ++c) {
      const int64_t m = out + c;
      const float *pixel = frame + r * row_stride + c * pixel_stride;
      if (!(pixel[3] > 0.0f)) continue;
      const float label = pixel[0], l = pixel[1], v = pixel[2];
      if (!(label >= 0.0f && label < (float)classes) || !isfinite(l) || !isfinite(v)) continue;
      const uint8_t k = (uint8_t)label;
      if (rule == LATEST || (rule == MIN_UNCERTAINTY && !(map_uncertainty[m] < v))) {
        map_labels[m] = k;
        map_cost[m] = l;
        map_uncertainty[m] = v;
        ++updated;
      } else if (rule == BAYESIAN) {
        const float w = 1.0f / (1.0f + v * v);
        if (c + AHEAD < cols) PREFETCH(state + (m + AHEAD) * state_width);
        float *vote = state + m * state_width, *sums = vote + classes;
        const float total = (sums[0] += w);
        const float sum = (sums[1] += w * l);
        const float squares = (sums[2] += w * (v * v + l * l));
        vote[k] += w;
        /* Only class k gained: the winner stays or becomes k. */
        if (map_labels[m] == UNKNOWN || vote[k] > vote[map_labels[m]]) map_labels[m] = k;
        map_cost[m] = class_costs[map_labels[m]];
        const float mean = sum / total, spread = squares / total - mean * mean;
        map_uncertainty[m] = spread > 0.0f ? sqrtf(spread) : 0.0f;
        ++updated;
      }
    }
  }
  return updated;
}
