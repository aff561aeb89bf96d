/*
 * Fusion of one projected frame into a window of a fused map: the compiled core of
 * riskaware_nav.maps.fusion (the rules are documented there).
 *
 * Plain C99 without the Python C API, loaded with ctypes. The frame is a rows x cols window,
 * per cell the floats label, cost, uncertainty, seen (> 0 where the frame sees the cell) or,
 * for log_probability, source pixel, seen; `pixel_stride` floats apart at `frame`, rows
 * `row_stride` apart. The map's
 * layers are pointers to the window's first cell, rows `stride` cells apart (the map's width).
 * The per-cell state holds `state_width` floats; it is read ahead of the update (a cell's
 * update waits on memory otherwise):
 * - bayesian: `classes` votes, then Σw, the weighted mean cost M, Σw(L - M)^2 (West's
 *   weighted update, centred: no cancellation) and Σw V^2;
 * - log_probability: the cell's class posterior, normalised, each class at least FLOOR.
 *   A frame's cell multiplies it by its source pixel's tempered likelihoods, p^tau, looked up
 *   from the pixel's uint8 quantised probabilities in `likelihood` (256 entries): the exp of
 *   adding tau log p to the log-posterior, renormalised as log-sum-exp would.
 */
#include <math.h>
#include <stdint.h>

#define UNKNOWN 255
#define LATEST 0
#define MIN_UNCERTAINTY 1
#define BAYESIAN 2
#define LOG_PROBABILITY 3
#define FLOOR 1e-12f /* least posterior of a class: ln 1e-12 = -27.6 nats below certainty */
#define AHEAD 16     /* cells of the state fetched ahead of their update */
#define MAX_CLASSES 254
#if defined(__GNUC__)
#define PREFETCH(address) __builtin_prefetch((address), 1)
#else
#define PREFETCH(address) ((void)0)
#endif

/* One frame cell into the posterior p of a map cell; sets its label, L and V̂. In float: the
 * posterior is normalised and V̂ centred (two passes over the classes), nothing cancels. */
static void update_posterior(float *restrict p, int known, const uint8_t *restrict quanta,
                             int32_t classes, const float *restrict likelihood,
                             const float *restrict class_costs,
                             const float *restrict spread_costs, uint8_t *label, float *cost,
                             float *uncertainty) {
  float gained[MAX_CLASSES];
  for (int32_t k = 0; k < classes; ++k) gained[k] = likelihood[quanta[k]];
  float total = 0.0f;
  if (known) {
    for (int32_t k = 0; k < classes; ++k) total += (p[k] *= gained[k]);
  } else {
    for (int32_t k = 0; k < classes; ++k) total += (p[k] = gained[k]);
  }
  const float inverse = 1.0f / total;
  float sum = 0.0f, mean = 0.0f;
  for (int32_t k = 0; k < classes; ++k) {
    const float value = p[k] * inverse;
    p[k] = value > FLOOR ? value : FLOOR;
    sum += p[k];
    mean += p[k] * spread_costs[k];
  }
  mean /= sum;
  float spread = 0.0f;
  int32_t best = 0;
  for (int32_t k = 0; k < classes; ++k) {
    const float d = spread_costs[k] - mean;
    spread += p[k] * d * d;
  }
  for (int32_t k = 1; k < classes; ++k) best = p[k] > p[best] ? k : best;
  *label = (uint8_t)best;
  *cost = class_costs[best];
  *uncertainty = sqrtf(spread / sum);
}

int64_t ra_fuse(int32_t rule, int32_t rows, int32_t cols, int64_t stride, int32_t classes,
                const float *frame, int64_t row_stride, int64_t pixel_stride,
                const float *class_costs, uint8_t *map_labels,
                float *map_cost, float *map_uncertainty, float *state, int64_t state_width,
                const uint8_t *probabilities, int64_t pixels, const float *likelihood,
                const float *spread_costs) {
  int64_t updated = 0;
  const int64_t seen_at = rule == LOG_PROBABILITY ? 1 : 3;
  for (int32_t r = 0; r < rows; ++r) {
    const int64_t out = (int64_t)r * stride;
    for (int32_t c = 0; c < cols; ++c) {
      const int64_t m = out + c;
      const float *pixel = frame + r * row_stride + c * pixel_stride;
      if (!(pixel[seen_at] > 0.0f)) continue;
      if (rule == LOG_PROBABILITY) {
        const float source = pixel[0];
        if (!(source >= 0.0f && source < (float)pixels)) continue;
        if (c + AHEAD < cols) PREFETCH(state + (m + AHEAD) * state_width);
        update_posterior(state + m * state_width, map_labels[m] != UNKNOWN,
                         probabilities + (int64_t)source * classes, classes, likelihood,
                         class_costs, spread_costs, map_labels + m, map_cost + m,
                         map_uncertainty + m);
        ++updated;
        continue;
      }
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
        const float total = (sums[0] += w), delta = l - sums[1];
        sums[1] += w / total * delta;
        sums[2] += w * delta * (l - sums[1]);
        sums[3] += w * v * v;
        vote[k] += w;
        /* Only class k gained: the winner stays or becomes k. */
        if (map_labels[m] == UNKNOWN || vote[k] > vote[map_labels[m]]) map_labels[m] = k;
        map_cost[m] = class_costs[map_labels[m]];
        const float spread = (sums[2] + sums[3]) / total;
        map_uncertainty[m] = spread > 0.0f ? sqrtf(spread) : 0.0f;
        ++updated;
      }
    }
  }
  return updated;
}
