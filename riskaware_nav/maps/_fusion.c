/*
 * Fusion of one projected frame into a window of a fused map: the compiled core of
 * riskaware_nav.maps.fusion (the rules are documented there).
 *
 * C99 without the Python C API (and GCC or Clang vector extensions for log_probability),
 * loaded with ctypes. ra_fuse: the frame is a rows x cols window, per cell the floats label,
 * cost, uncertainty, seen (> 0 where the frame sees the cell), `pixel_stride` floats apart at
 * `frame`, rows `row_stride` apart. ra_fuse_view (log_probability) projects each window cell
 * into the frame itself and reads the pixel's uint8 quantised class probabilities. The map's
 * layers are pointers to the window's first cell, rows `stride` cells apart (the map's width).
 * The per-cell state holds `state_width` floats; it is read ahead of the update (a cell's
 * update waits on memory otherwise):
 * - bayesian: `classes` votes, then Σw, the weighted mean cost M, Σw(L - M)^2 (West's
 *   weighted update, centred: no cancellation) and Σw V^2;
 * - log_probability: the cell's class posterior, normalised, each class at least FLOOR, 0
 *   past the last class (the state is padded to 4 classes; all 0 in a cell never seen). A view
 *   multiplies it by its pixel's tempered likelihoods, p^tau, looked up from the pixel's quanta
 *   (256 entries a table): the exp of adding tau log p to the log-posterior, renormalised as
 *   log-sum-exp would; four classes at a time. A view changes only the posteriors and marks
 *   the cells it changed (a span of columns a row); ra_read_posteriors makes their label, L
 *   and V̂ when the map is read, once for all the views since the last read.
 */
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define UNKNOWN 255
#define LATEST 0
#define MIN_UNCERTAINTY 1
#define BAYESIAN 2
#define FLOOR 1e-12f /* least posterior of a class: ln 1e-12 = -27.6 nats below certainty */
#define AHEAD 16     /* cells of the state fetched ahead of their update */
#define BATCH 16     /* log_probability cells updated together */
#define MAX_CLASSES 254
#define LANES 4
#define MAX_GROUPS ((MAX_CLASSES + LANES - 1) / LANES)
#if defined(__GNUC__)
#define PREFETCH(address) __builtin_prefetch((address), 1)
#else
#define PREFETCH(address) ((void)0)
#endif

/* Four classes of a posterior at once (GCC and Clang vector extensions); `lanes_at` for
 * memory that is only float-aligned. */
typedef float lanes __attribute__((vector_size(16)));
typedef float lanes_at __attribute__((vector_size(16), aligned(4), may_alias));
typedef int32_t masks __attribute__((vector_size(16)));

static inline float total_of(lanes v) { return (v[0] + v[1]) + (v[2] + v[3]); }

/* The tempered likelihoods of classes k..k+3 of one pixel (0 past the last class). */
static inline lanes gather(const uint8_t *restrict quanta, int32_t k, int32_t classes,
                           const float *restrict likelihood) {
  if (k + LANES <= classes)
    return (lanes){likelihood[quanta[k]], likelihood[quanta[k + 1]], likelihood[quanta[k + 2]],
                   likelihood[quanta[k + 3]]};
  lanes out = {0.0f, 0.0f, 0.0f, 0.0f};
  for (int32_t j = 0; k + j < classes; ++j) out[j] = likelihood[quanta[k + j]];
  return out;
}

/* The map cells a batch updates together: their updates are independent, so the processor
 * overlaps their long chains (a division, a square root) instead of waiting on each. */
typedef struct {
  int32_t count;
  int64_t cell[BATCH];             /* offset from the window's first cell */
  const uint8_t *quanta[BATCH];    /* the cell's pixel's quanta */
  const float *likelihood[BATCH];  /* the tempered likelihoods of its weight level */
} batch;

/* One view of each cell of the batch into its posterior p (`state_width` floats: 4 per group,
 * 0 past the last class; all 0 in a cell never seen): multiplied by the view's likelihoods,
 * renormalised and floored (`floors`: FLOOR per class, 0 past the last). The label, L and V̂
 * are left to ra_read_posteriors. */
static inline __attribute__((always_inline)) void
update_posteriors(const batch *b, int32_t classes, const lanes *restrict floors, float *state,
                  int64_t state_width) {
  const int32_t groups = (classes + LANES - 1) / LANES;
  lanes posterior[BATCH][MAX_GROUPS];
  float inverse[BATCH];
  for (int32_t i = 0; i < b->count; ++i) {
    const float *p = state + b->cell[i] * state_width;
    const int known = p[0] != 0.0f; /* class 0 is at least FLOOR in a cell seen */
    lanes sum = {0.0f, 0.0f, 0.0f, 0.0f};
    for (int32_t g = 0; g < groups; ++g) {
      const lanes gained = gather(b->quanta[i], g * LANES, classes, b->likelihood[i]);
      posterior[i][g] = known ? (lanes)(*(const lanes_at *)(p + g * LANES)) * gained : gained;
      sum += posterior[i][g];
    }
    inverse[i] = total_of(sum);
  }
  for (int32_t i = 0; i < b->count; ++i) inverse[i] = 1.0f / inverse[i];
  for (int32_t i = 0; i < b->count; ++i) {
    float *p = state + b->cell[i] * state_width;
    for (int32_t g = 0; g < groups; ++g) {
      const lanes value = posterior[i][g] * inverse[i];
      const masks above = value > floors[g];
      *(lanes_at *)(p + g * LANES) = (lanes)(((masks)value & above) | ((masks)floors[g] & ~above));
    }
  }
}

int64_t ra_fuse(int32_t rule, int32_t rows, int32_t cols, int64_t stride, int32_t classes,
                const float *frame, int64_t row_stride, int64_t pixel_stride,
                const float *class_costs, uint8_t *map_labels, float *map_cost,
                float *map_uncertainty, float *state, int64_t state_width) {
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

/* The weight level (1..levels) of a view of the ground through pixel (u, v); see the layout
 * of `view` at ra_fuse_view. w = min(1, cell / gsd) cos(theta) (1 - rho^2 / 2). */
static int32_t weight_level(const double *view, double u, double v, int32_t levels) {
  const double a = (u - view[15]) / view[13], b = (v - view[16]) / view[14];
  /* The ray (a, b, 1) of the optical frame: |ray| cos(theta) downwards, |ray| = 1 / cos(alpha). */
  const double down = -(view[17] * a + view[18] * b + view[19]);
  const double cos_theta = down / sqrt(a * a + b * b + 1.0), ratio = 1.0 / down;
  /* The pixel's footprint: (h / f)^2 (cos(alpha) / cos(theta))^3 square metres. */
  const double gsd = view[20] / sqrt(view[13] * view[14]) * ratio * sqrt(ratio);
  const double du = u - view[15], dv = v - view[16];
  const double rho2 = (du * du + dv * dv) / view[22];
  const double fine = view[21] < gsd ? view[21] / gsd : 1.0;
  const double weight = fine * cos_theta * (1.0 - 0.5 * (rho2 < 1.0 ? rho2 : 1.0));
  const int32_t level = (int32_t)(weight * levels + 0.5);
  return level < 1 ? 1 : level > levels ? levels : level;
}

/* ra_fuse_view's work, inlined with the class count a constant for the usual 12 classes (the
 * class loops unroll, and nothing is reloaded around the batches' updates). */
static inline __attribute__((always_inline)) int64_t
fuse_view(int32_t row0, int32_t row1, int32_t cols, int64_t stride, int32_t classes,
          const double *view, int32_t image_rows, int32_t image_cols,
          const uint8_t *probabilities, const float *likelihood, int32_t weight_levels,
          const uint8_t *levels, float *state, int64_t state_width, int32_t *dirty,
          int32_t col0) {
  lanes floors[MAX_GROUPS];
  const int32_t groups = (classes + LANES - 1) / LANES;
  for (int32_t k = 0; k < groups * LANES; ++k)
    floors[k / LANES][k % LANES] = k < classes ? FLOOR : 0.0f;
  const double *h = view;
  batch pending = {0, {0}, {0}, {0}};
  int64_t updated = 0;
  for (int32_t r = row0; r < row1; ++r) {
    const int64_t out = (int64_t)r * stride;
    const double dy = view[10] - view[11] * r;
    int32_t first = cols, last = -1; /* the row's cells this view sets */
    for (int32_t c = 0; c < cols; ++c) {
      const double depth = h[6] * c + h[7] * r + h[8];
      const double dx = view[9] + view[11] * c;
      if (!(depth > 0.0) || !(dx * dx + dy * dy <= view[12])) continue;
      const double inverse = 1.0 / depth;
      const double u = (h[0] * c + h[1] * r + h[2]) * inverse;
      const double v = (h[3] * c + h[4] * r + h[5]) * inverse;
      if (!(u > -0.5 && u < image_cols - 0.5 && v > -0.5 && v < image_rows - 0.5)) continue;
      const int64_t m = out + c;
      /* u, v > -0.5: the truncation is the rounding down. */
      const int64_t source = (int64_t)(v + 0.5) * image_cols + (int64_t)(u + 0.5);
      PREFETCH(state + m * state_width);
      PREFETCH(state + m * state_width + state_width - 1);
      if (first == cols) first = c;
      last = c;
      pending.cell[pending.count] = m;
      pending.quanta[pending.count] = probabilities + source * classes;
      pending.likelihood[pending.count] =
          weight_levels > 0 ? likelihood + 256 * (levels[source] - 1) : likelihood;
      if (++pending.count == BATCH) {
        update_posteriors(&pending, classes, floors, state, state_width);
        updated += pending.count;
        pending.count = 0;
      }
    }
    if (last < 0) continue;
    int32_t *span = dirty + 2 * (int64_t)r;
    if (span[0] >= span[1]) {
      span[0] = col0 + first;
      span[1] = col0 + last + 1;
    } else {
      if (col0 + first < span[0]) span[0] = col0 + first;
      if (col0 + last + 1 > span[1]) span[1] = col0 + last + 1;
    }
  }
  update_posteriors(&pending, classes, floors, state, state_width);
  updated += pending.count;
  return updated;
}

/* Each pixel's weight level (1..weight_levels: weight_level at its centre) into `levels`
 * (image_rows x image_cols bytes), for ra_fuse_view with view_geometry weights. */
void ra_weight_levels(const double *view, int32_t image_rows, int32_t image_cols,
                      int32_t weight_levels, uint8_t *levels) {
  for (int32_t v = 0; v < image_rows; ++v)
    for (int32_t u = 0; u < image_cols; ++u)
      levels[(int64_t)v * image_cols + u] = (uint8_t)weight_level(view, u, v, weight_levels);
}

/*
 * log_probability: one frame into rows row0 .. row1 - 1 of a window of the map (cols columns;
 * `state` and `dirty` at the window's row 0), projected here cell by cell: calls on disjoint
 * row ranges may run at once. `view` (doubles): [0..8] the homography window cell (col, row, 1) -> homogeneous image
 * pixel (row-major); [9], [10] the ground offset (x, y) of cell (0, 0) from the camera, [11]
 * the cell size, [12] max_range squared; [13..16] fx, fy, cx, cy; [17..19] the map z of the
 * optical frame's x, y, z axes; [20] the camera's height, [21] the cell size, [22] the image's
 * half-diagonal squared (px^2). A cell is seen when it is in front of the camera, within
 * max_range of the point below it and its nearest pixel lies inside the image_rows x
 * image_cols image; that pixel's quanta (`classes` bytes each) pick the tempered likelihoods
 * from `likelihood`: 256 entries, or with `weight_levels` > 0 one table of 256 per weight
 * level 1..weight_levels, the pixel's in `levels` (ra_weight_levels; unused without weights).
 * Only the posteriors
 * change: `dirty` (2 int32 a window row: the first and one past the last map column of the
 * row's cells to read again; empty when first >= last) widens to every cell the view set,
 * `col0` the window's first map column; ra_read_posteriors makes their label, L and V̂.
 */
int64_t ra_fuse_view(int32_t row0, int32_t row1, int32_t cols, int64_t stride, int32_t classes,
                     const double *view, int32_t image_rows, int32_t image_cols,
                     const uint8_t *probabilities, const float *likelihood,
                     int32_t weight_levels, const uint8_t *levels, float *state,
                     int64_t state_width, int32_t *dirty, int32_t col0) {
#define FUSE_VIEW(n)                                                                        \
  fuse_view(row0, row1, cols, stride, (n), view, image_rows, image_cols, probabilities,     \
            likelihood, weight_levels, levels, state, state_width, dirty, col0)
  return classes == 12 ? FUSE_VIEW(12) : FUSE_VIEW(classes);
#undef FUSE_VIEW
}

/* The first class of the greatest posterior p (as a scan from class 0 with > finds it); the
 * lanes past the last class are 0, below every class's FLOOR. */
static inline int32_t argmax_of(const float *p, int32_t groups) {
  lanes top = *(const lanes_at *)p;
  for (int32_t g = 1; g < groups; ++g) {
    const lanes value = *(const lanes_at *)(p + g * LANES);
    const masks above = value > top;
    top = (lanes)(((masks)value & above) | ((masks)top & ~above));
  }
  const float a = top[0] > top[1] ? top[0] : top[1], b = top[2] > top[3] ? top[2] : top[3];
  const float most = a > b ? a : b;
  masks first = {INT32_MAX, INT32_MAX, INT32_MAX, INT32_MAX};
  for (int32_t g = groups - 1; g >= 0; --g) {
    const masks at = (lanes)(*(const lanes_at *)(p + g * LANES)) == most;
    const masks index = (masks){0, 1, 2, 3} + g * LANES;
    first = (index & at) | (first & ~at);
  }
  const int32_t c = first[0] < first[1] ? first[0] : first[1];
  const int32_t d = first[2] < first[3] ? first[2] : first[3];
  return c < d ? c : d;
}

/* The label, L and V̂ of map cells from .. to - 1 (skipping those never seen); returns how many.
 * Inlined with `groups` a constant for 9 to 12 classes (the usual 12): the class loops unroll. */
static inline __attribute__((always_inline)) int64_t
read_cells(int64_t from, int64_t to, int32_t groups, const lanes *restrict spread,
           const float *class_costs, uint8_t *map_labels, float *map_cost,
           float *map_uncertainty, const float *state, int64_t state_width) {
  int64_t read = 0;
  for (int64_t m = from; m < to; ++m) {
    const float *p = state + m * state_width;
    if (p[0] == 0.0f) continue; /* never seen */
    lanes moment = {0.0f, 0.0f, 0.0f, 0.0f}, squares = {0.0f, 0.0f, 0.0f, 0.0f};
    for (int32_t g = 0; g < groups; ++g)
      moment += (lanes)(*(const lanes_at *)(p + g * LANES)) * spread[g];
    /* The posterior sums to 1 within float rounding (the floors add at most 254e-12). */
    const float mean = total_of(moment);
    for (int32_t g = 0; g < groups; ++g) {
      const lanes d = spread[g] - mean;
      squares += (lanes)(*(const lanes_at *)(p + g * LANES)) * d * d;
    }
    const int32_t best = argmax_of(p, groups);
    map_labels[m] = (uint8_t)best;
    map_cost[m] = class_costs[best];
    map_uncertainty[m] = sqrtf(total_of(squares));
    ++read;
  }
  return read;
}

/*
 * log_probability: the label (the posterior's argmax), L (its class cost) and V̂ (the std of
 * `spread_costs` under the posterior) of the cells of a rows-row map whose posteriors changed:
 * in row r, map columns dirty[2r] .. dirty[2r + 1] - 1 (cells never seen, all 0, are skipped);
 * every row's span is emptied. The layers and the state are the map's (rows `stride` cells
 * apart). Returns the cells read. In float: the posterior is normalised and V̂ centred, so
 * nothing cancels.
 */
int64_t ra_read_posteriors(int32_t rows, int64_t stride, int32_t classes, int32_t *dirty,
                           const float *class_costs, const float *spread_costs,
                           uint8_t *map_labels, float *map_cost, float *map_uncertainty,
                           const float *state, int64_t state_width) {
  lanes spread[MAX_GROUPS];
  const int32_t groups = (classes + LANES - 1) / LANES;
  for (int32_t k = 0; k < groups * LANES; ++k)
    spread[k / LANES][k % LANES] = k < classes ? spread_costs[k] : 0.0f;
  int64_t read = 0;
  for (int32_t r = 0; r < rows; ++r) {
    int32_t *span = dirty + 2 * (int64_t)r;
    const int64_t from = r * stride + span[0], to = r * stride + span[1];
#define READ_CELLS(n)                                                                          \
  read_cells(from, to, (n), spread, class_costs, map_labels, map_cost, map_uncertainty, state, \
             state_width)
    read += groups == 3 ? READ_CELLS(3) : READ_CELLS(groups);
#undef READ_CELLS
    span[0] = span[1] = 0;
  }
  return read;
}

/* A rolling window's move: cell (r, c) of a rows x cols array of `cell_bytes`-byte cells goes
 * to (r + dr, c + dc) in place; cells that leave are dropped, those that enter take `fill`
 * (`cell_bytes` bytes). Rows are visited in the order that never overwrites a source. */
void ra_shift(uint8_t *cells, int64_t rows, int64_t cols, int64_t cell_bytes, int64_t dr,
              int64_t dc, const uint8_t *fill) {
  const int64_t row_bytes = cols * cell_bytes, kept = cols - (dc > 0 ? dc : -dc);
  for (int64_t i = 0; i < rows; ++i) {
    const int64_t r = dr > 0 ? rows - 1 - i : i, source = r - dr;
    uint8_t *row = cells + r * row_bytes;
    int64_t first = 0, last = cols; /* the cells of the row to fill */
    if (source >= 0 && source < rows && kept > 0) {
      const uint8_t *from = cells + source * row_bytes + (dc < 0 ? -dc : 0) * cell_bytes;
      memmove(row + (dc > 0 ? dc : 0) * cell_bytes, from, (size_t)(kept * cell_bytes));
      first = dc > 0 ? 0 : kept;
      last = dc > 0 ? dc : cols;
    }
    for (int64_t c = first; c < last; ++c) memcpy(row + c * cell_bytes, fill, (size_t)cell_bytes);
  }
}
