/*
 * Exact A* on a grid of cell costs: the compiled core of riskaware_nav.planning.planner.
 *
 * Plain C99 without the Python C API, loaded with ctypes. The path cost is the sum of the
 * costs of the cells on the path, start included; a diagonal step costs sqrt(2) times the
 * entered cell's cost when sqrt2_diagonal is set. Costs are read as float32 or float64 and
 * accumulated in double. +inf cells are impassable. A search can be stopped: it reads a
 * stop flag (set by another thread) and the clock every CHECK_EVERY expansions.
 */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#endif
#include <float.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#else
#include <time.h>
#endif

#define SQRT2 1.41421356237309504880
#define CHECK_EVERY 1024 /* expansions between two looks at the stop flag and the clock */

/* Seconds of a monotonic clock. */
static double now_seconds(void)
{
#if defined(_WIN32)
  LARGE_INTEGER frequency, counter;
  QueryPerformanceFrequency(&frequency);
  QueryPerformanceCounter(&counter);
  return (double)counter.QuadPart / (double)frequency.QuadPart;
#else
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
#endif
}

/*
 * A monotone priority queue (a radix heap): A* with a consistent heuristic never pushes a
 * priority below the last one popped. Non-negative doubles compare like their IEEE-754 bit
 * patterns; bucket k holds the keys whose highest bit differing from the last popped key is
 * bit k - 1 (bucket 0: equal keys, popped last in first out).
 */
typedef struct {
  uint64_t key;
  int32_t row;
  int32_t col;
} Entry;

typedef struct {
  Entry *data;
  size_t size;
  size_t capacity;
} Bucket;

typedef struct {
  Bucket buckets[65];
  uint64_t occupied; /* bit k - 1 is set when bucket k > 0 is not empty */
  uint64_t last;
  size_t size;
} Queue;

/* The number of significant bits of x: 0 for 0, 64 for a set top bit. */
static int bit_length(uint64_t x)
{
#if defined(__GNUC__)
  return x ? 64 - __builtin_clzll(x) : 0;
#else
  int n = 0;
  for (; x; x >>= 1) {
    n++;
  }
  return n;
#endif
}

/* The index of the lowest set bit of x != 0. */
static int lowest_bit(uint64_t x)
{
#if defined(__GNUC__)
  return __builtin_ctzll(x);
#else
  int n = 0;
  for (; !(x & 1); x >>= 1) {
    n++;
  }
  return n;
#endif
}

static int bucket_grow(Bucket *bucket)
{
  size_t capacity = bucket->capacity ? 2 * bucket->capacity : 256;
  Entry *data = realloc(bucket->data, capacity * sizeof(Entry));
  if (data == NULL) {
    return -1;
  }
  bucket->data = data;
  bucket->capacity = capacity;
  return 0;
}

/* Appends to bucket k; 0, or -1 when out of memory. */
static inline int queue_append(Queue *queue, int k, Entry entry)
{
  Bucket *bucket = &queue->buckets[k];
  if (bucket->size == bucket->capacity && bucket_grow(bucket) != 0) {
    return -1;
  }
  bucket->data[bucket->size++] = entry;
  if (k > 0) {
    queue->occupied |= (uint64_t)1 << (k - 1);
  }
  return 0;
}

/* Returns 0, or -1 when out of memory. */
static int queue_push(Queue *queue, double priority, int32_t row, int32_t col)
{
  uint64_t key;
  memcpy(&key, &priority, sizeof key);
  if (key < queue->last) {
    key = queue->last; /* rounding can undercut the last priority by an ulp */
  }
  queue->size++;
  return queue_append(queue, bit_length(key ^ queue->last), (Entry){key, row, col});
}

/* Pops an entry of the smallest key from a non-empty queue; 0, or -1 when out of memory. */
static int queue_pop(Queue *queue, Entry *top)
{
  Bucket *equal = &queue->buckets[0];
  if (equal->size == 0) {
    int k = lowest_bit(queue->occupied) + 1;
    Bucket *bucket = &queue->buckets[k];
    uint64_t smallest = bucket->data[0].key;
    for (size_t i = 1; i < bucket->size; i++) {
      if (bucket->data[i].key < smallest) {
        smallest = bucket->data[i].key;
      }
    }
    queue->last = smallest;
    for (size_t i = 0; i < bucket->size; i++) {
      /* every entry moves to a lower bucket */
      Entry entry = bucket->data[i];
      if (queue_append(queue, bit_length(entry.key ^ smallest), entry) != 0) {
        return -1;
      }
    }
    bucket->size = 0;
    queue->occupied &= ~((uint64_t)1 << (k - 1));
  }
  queue->size--;
  *top = equal->data[--equal->size];
  return 0;
}

static void queue_free(Queue *queue)
{
  for (int k = 0; k < 65; k++) {
    free(queue->buckets[k].data);
  }
}

/* The 4 orthogonal steps, then the 4 diagonal ones. */
static const int32_t STEP_ROW[8] = {-1, 0, 0, 1, -1, -1, 1, 1};
static const int32_t STEP_COL[8] = {0, -1, 1, 0, -1, 1, -1, 1};

/* Grid distance in steps weighted like the cost model: Manhattan, Chebyshev or octile. */
static double distance(int32_t dr, int32_t dc, int32_t connectivity, int32_t sqrt2_diagonal)
{
  int32_t hi = dr > dc ? dr : dc;
  int32_t lo = dr > dc ? dc : dr;
  if (connectivity == 4) {
    return (double)(hi + lo);
  }
  return sqrt2_diagonal ? hi + (SQRT2 - 1.0) * lo : (double)hi;
}

/* A growable array of cell indices. */
typedef struct {
  int32_t *data;
  size_t size;
  size_t capacity;
} Cells;

/* Appends cell; 0, or -1 when out of memory. */
static int cells_push(Cells *cells, int32_t cell)
{
  if (cells->size == cells->capacity) {
    size_t capacity = cells->capacity ? 2 * cells->capacity : 256;
    int32_t *data = realloc(cells->data, capacity * sizeof(int32_t));
    if (data == NULL) {
      return -1;
    }
    cells->data = data;
    cells->capacity = capacity;
  }
  cells->data[cells->size++] = cell;
  return 0;
}

/*
 * The canonical tie-break. Among the cheapest paths to a cell, the path of fewest cells; among
 * those, the one whose walk back from the end cell takes, at every cell, the first such
 * predecessor in STEP order (k = 0, 1, ...: the predecessor cell - STEP[k]). The predecessors
 * of a cell v on a cheapest path are the expanded cells p with g(p) + w(p, v) == g(v) exactly
 * (w: the step weight times v's cost); the search expands every cell of f <= the end's f, so
 * they are all expanded and the result depends on the map only, not on the queue's order.
 */
typedef struct {
  const double *g;
  const float *cost32;
  const double *cost64;
  int32_t rows;
  int32_t cols;
  int32_t connectivity;
  const double *step_weight;
  int32_t *count; /* fewest cells of a cheapest path from start; 0 = not known yet */
} Dag;

/*
 * The predecessor of cell on a cheapest path through step k, or -1. Requires g(p) < g(cell):
 * otherwise float64 sums absorbed the step (see ra_astar's -2).
 */
static int32_t dag_predecessor(const Dag *dag, int32_t cell, int k)
{
  int32_t r = cell / dag->cols - STEP_ROW[k];
  int32_t c = cell % dag->cols - STEP_COL[k];
  if (r < 0 || r >= dag->rows || c < 0 || c >= dag->cols) {
    return -1;
  }
  int32_t before = r * dag->cols + c;
  double g_before = -dag->g[before];
  double g_cell = -dag->g[cell];
  double cell_cost = dag->cost32 ? dag->cost32[cell] : dag->cost64[cell];
  if (!(g_before > 0 && g_before < g_cell && g_before + dag->step_weight[k] * cell_cost == g_cell)) {
    return -1;
  }
  return before;
}

/*
 * Fill dag->count for end and the cells of its cheapest paths (depth first, without
 * recursion). Returns 0, -1 when out of memory, -2 when a cell has no predecessor.
 */
static int dag_count(Dag *dag, int32_t end, Cells *stack)
{
  stack->size = 0;
  if (dag->count[end] != 0) {
    return 0;
  }
  if (cells_push(stack, end) != 0) {
    return -1;
  }
  while (stack->size > 0) {
    int32_t cell = stack->data[stack->size - 1];
    if (dag->count[cell] != 0) {
      stack->size--;
      continue;
    }
    int32_t fewest = 0;
    int unknown = 0;
    for (int k = 0; k < dag->connectivity; k++) {
      int32_t before = dag_predecessor(dag, cell, k);
      if (before < 0) {
        continue;
      }
      if (dag->count[before] == 0) {
        unknown = 1;
        if (cells_push(stack, before) != 0) {
          return -1;
        }
      } else if (fewest == 0 || dag->count[before] < fewest) {
        fewest = dag->count[before];
      }
    }
    if (unknown) {
      continue;
    }
    if (fewest == 0) {
      return -2;
    }
    dag->count[cell] = fewest + 1;
    stack->size--;
  }
  return 0;
}

/* Write the canonical path from end back to start; returns its number of cells. */
static int64_t dag_trace(const Dag *dag, int32_t end, int32_t *path)
{
  int64_t length = 0;
  int32_t cell = end;
  path[length++] = cell;
  while (dag->count[cell] > 1) {
    for (int k = 0; k < dag->connectivity; k++) {
      int32_t before = dag_predecessor(dag, cell, k);
      if (before >= 0 && dag->count[before] == dag->count[cell] - 1) {
        cell = before;
        break;
      }
    }
    path[length++] = cell;
  }
  return length;
}

/*
 * The canonical path to the cheapest end cell (the goal, or the cheapest-to-reach targets,
 * the fewest-cells one, then the lowest index). Returns the number of cells written to path,
 * -1 when out of memory, or -2 when a cell has no predecessor (costs so far apart that
 * float64 sums absorb the small ones).
 */
static int64_t canonical_path(Dag *dag, int32_t start, const Cells *ends, int32_t *path,
  double *path_cost)
{
  Cells stack = {0};
  int64_t length = -1;
  int32_t best = -1;
  double best_g = 0;
  dag->count[start] = 1;
  for (size_t i = 0; i < ends->size; i++) {
    int32_t end = ends->data[i];
    double g_end = -dag->g[end];
    if (best >= 0 && g_end > best_g) {
      continue;
    }
    int status = dag_count(dag, end, &stack);
    if (status != 0) {
      length = status;
      goto done;
    }
    if (best < 0 || g_end < best_g || dag->count[end] < dag->count[best] ||
      (dag->count[end] == dag->count[best] && end < best)) {
      best = end;
      best_g = g_end;
    }
  }
  *path_cost = best_g;
  length = dag_trace(dag, best, path);

done:
  free(stack.data);
  return length;
}

/* ra_astar's search; inlined twice, so the compiler specialises it for float32 and float64. */
static inline int64_t search(
  const float *cost32, const double *cost64, int32_t rows, int32_t cols, int32_t start,
  int32_t goal, const uint8_t *targets, int32_t connectivity, int32_t sqrt2_diagonal,
  double h_scale, const volatile int32_t *stop, double time_limit, int32_t *path,
  double *path_cost)
{
  const double deadline = now_seconds() + time_limit;
  uint64_t expansions = 0;
  const size_t cells = (size_t)rows * (size_t)cols;
  const int32_t goal_row = goal / cols;
  const int32_t goal_col = goal % cols;
  double step_weight[8];
  for (int k = 0; k < 8; k++) {
    step_weight[k] = (k >= 4 && sqrt2_diagonal) ? SQRT2 : 1.0;
  }

  /* g: 0 = not reached yet, > 0 = best cost so far, < 0 = -(final cost) of an expanded cell.
   * calloc hands out zeroed pages lazily, so a short search on a big map stays cheap. */
  double *g = calloc(cells, sizeof(double));
  int32_t *count = calloc(cells, sizeof(int32_t));
  Queue queue = {0};
  Cells ends = {0};
  int64_t length = -1;
  if (g == NULL || count == NULL) {
    goto done;
  }

  g[start] = cost32 ? cost32[start] : cost64[start];
  if (queue_push(&queue, g[start], start / cols, start % cols) != 0) {
    goto done;
  }
  /* After the first end cell pops (f = its cost F), every cell of f <= F is expanded too, so
   * that all the cells of all the cheapest paths are (canonical_path); the slack covers the
   * rounding of f = g + h. */
  uint64_t key_bound = UINT64_MAX;
  while (queue.size > 0) {
    if (expansions++ % CHECK_EVERY == 0) {
      if (stop != NULL && *stop != 0) {
        length = -3;
        goto done;
      }
      if (now_seconds() > deadline) {
        length = -4;
        goto done;
      }
    }
    Entry top;
    if (queue_pop(&queue, &top) != 0) {
      goto done;
    }
    if (top.key > key_bound) {
      break;
    }
    int32_t row = top.row;
    int32_t col = top.col;
    int32_t idx = row * cols + col;
    double g_idx = g[idx];
    if (g_idx < 0) {
      continue; /* a stale entry of an expanded cell */
    }
    g[idx] = -g_idx;
    if (targets ? targets[idx] != 0 : idx == goal) {
      if (cells_push(&ends, idx) != 0) {
        goto done;
      }
      if (key_bound == UINT64_MAX) {
        double slack = g_idx * (1.0 + 1e-12);
        memcpy(&key_bound, &slack, sizeof key_bound);
      }
      continue;
    }
    for (int k = 0; k < connectivity; k++) {
      int32_t r = row + STEP_ROW[k];
      int32_t c = col + STEP_COL[k];
      if (r < 0 || r >= rows || c < 0 || c >= cols) {
        continue;
      }
      int32_t next = r * cols + c;
      double g_next = g[next];
      if (g_next < 0) {
        continue;
      }
      double cell_cost = cost32 ? cost32[next] : cost64[next];
      if (!(cell_cost <= DBL_MAX)) {
        continue; /* impassable */
      }
      double candidate = g_idx + step_weight[k] * cell_cost;
      if (g_next != 0 && candidate >= g_next) {
        continue;
      }
      g[next] = candidate;
      double h = h_scale * distance(abs(r - goal_row), abs(c - goal_col), connectivity,
        sqrt2_diagonal);
      if (queue_push(&queue, candidate + h, r, c) != 0) {
        goto done;
      }
    }
  }
  length = 0;
  if (ends.size > 0) {
    Dag dag = {g, cost32, cost64, rows, cols, connectivity, step_weight, count};
    length = canonical_path(&dag, start, &ends, path, path_cost);
  }

done:
  free(g);
  free(count);
  free(ends.data);
  queue_free(&queue);
  return length;
}

/*
 * Cheapest path from start to goal (or, when targets is not NULL, to the cheapest-to-reach
 * cell whose targets byte is non-zero; pass h_scale = 0 then), ties broken canonically (see
 * canonical_path: the fewest cells, then the first predecessor in STEP order walking back).
 *
 * cost: rows x cols, row-major, float32 when is_float32 else float64; all costs > 0 or +inf.
 * h_scale: a lower bound of every passable cell's cost (the heuristic is h_scale x distance).
 * path: capacity rows x cols; receives the cell indices (row-major) from the end cell back
 * to start.
 * stop: NULL, or a flag another thread may set non-zero to stop the search.
 * time_limit: seconds the search may run (+inf: no limit).
 * path_cost: receives the path's cost.
 * Returns the number of cells on the path, 0 when no path exists, -1 when out of memory,
 * -2 when the path cannot be traced back (see canonical_path), -3 when stopped by the flag,
 * -4 when out of time. Both are looked at before the first expansion and every CHECK_EVERY
 * after.
 */
int64_t ra_astar(
  const void *cost, int32_t is_float32, int32_t rows, int32_t cols, int32_t start, int32_t goal,
  const uint8_t *targets, int32_t connectivity, int32_t sqrt2_diagonal, double h_scale,
  const volatile int32_t *stop, double time_limit, int32_t *path, double *path_cost)
{
  if (is_float32) {
    return search((const float *)cost, NULL, rows, cols, start, goal, targets, connectivity,
      sqrt2_diagonal, h_scale, stop, time_limit, path, path_cost);
  }
  return search(NULL, (const double *)cost, rows, cols, start, goal, targets, connectivity,
    sqrt2_diagonal, h_scale, stop, time_limit, path, path_cost);
}
