/* The two resamplings of agent/augment/resample.py as CPU loops, compiled by agent/augment/native.py.

   Images are contiguous (N, C, H, W) batches; the output is (N, C, Ho, Wo). The index and weight
   tables are per sample, (N, Ho) for rows and (N, Wo) for columns, so each sample has its own
   crop, shift or scale, and every row and channel of a sample shares its column table.
   An index outside the image reads zero (padding). A call does samples [0, n) of the pointers it is given: the
   Python side splits a batch into blocks and runs them on its threads (ctypes releases the GIL).

   Why these exist: torch's CPU kernels for the same maths (gather with an int64 index as large as
   the output, grid_sample, interpolate on a padded canvas) move 2-5x more bytes than needed on
   84x84 frames; these read each source row once per output row and write each output once. */

#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#define MAX_WIDTH 4096
#define PLANE_BYTES (1 << 18)  /* per-thread scratch for one output plane (84x84 float32: 28 KB) */

static _Thread_local char plane_scratch[PLANE_BYTES];

/* Where to build an output plane of `bytes`: the scratch (then stream_out), or straight in `dst`
   when it does not fit. */
static char *plane_for(char *dst, size_t bytes) { return bytes <= PLANE_BYTES ? plane_scratch : dst; }

/* Copy a finished plane to the output with streaming stores: they skip reading the destination's
   lines into cache before overwriting them, a third of the memory traffic of a float32 batch.
   `sfence` at the end of each kernel call orders them before the caller reads the output. */
static void stream_out(char *restrict dst, const char *restrict src, size_t bytes) {
    if (src == dst) return;
#if defined(__SSE2__)
    size_t head = (size_t)(-(uintptr_t)dst & 15);
    if (head > bytes) head = bytes;
    memcpy(dst, src, head);
    dst += head, src += head, bytes -= head;
    for (; bytes >= 16; bytes -= 16, dst += 16, src += 16)
        _mm_stream_si128((__m128i *)dst, _mm_loadu_si128((const __m128i *)src));
#endif
    memcpy(dst, src, bytes);
}

static void stream_fence(void) {
#if defined(__SSE2__)
    _mm_sfence();
#endif
}

/* A sample's column table as runs, so that each output row is a few memcpy/memset calls: run k
   fills output columns [start[k], start[k] + length[k]) from source columns from[k], from[k] + 1, ...
   (-1: zeros). A crop or shift is one or two runs, plus one run per replicated edge column. */
static int64_t column_runs(const int32_t *cols, int64_t wo, int32_t *start, int32_t *from, int32_t *length) {
    int64_t k = -1;
    for (int64_t j = 0; j < wo; j++) {
        int extends = k >= 0 && (from[k] < 0 ? cols[j] < 0 : cols[j] == from[k] + length[k]);
        if (extends) {
            length[k]++;
        } else {
            k++;
            start[k] = (int32_t)j, from[k] = cols[j] < 0 ? -1 : cols[j], length[k] = 1;
        }
    }
    return k + 1;
}

/* out[n, c, i, j] = x[n, c, rows[n, i], cols[n, j]], zero where either index is -1.
   Pure copies of `size`-byte elements, so integer crops stay exact in any dtype. */
int augment_gather(const void *src, void *dst, int size, int64_t n, int64_t c, int64_t h, int64_t w,
                   int64_t ho, int64_t wo, const int32_t *rows, const int32_t *cols) {
    int32_t start[MAX_WIDTH], from[MAX_WIDTH], length[MAX_WIDTH];
    if (wo > MAX_WIDTH || (size != 1 && size != 2 && size != 4 && size != 8)) return -1;
    const size_t row_bytes = (size_t)(w * size), out_row_bytes = (size_t)(wo * size);
    for (int64_t s = 0; s < n; s++) {
        const int32_t *rs = rows + s * ho;
        const int64_t runs = column_runs(cols + s * wo, wo, start, from, length);
        for (int64_t ch = 0; ch < c; ch++) {
            const char *img = (const char *)src + (s * c + ch) * h * (int64_t)row_bytes;
            char *out = (char *)dst + (s * c + ch) * ho * (int64_t)out_row_bytes, *o = plane_for(out, ho * out_row_bytes);
            char *const plane = o;
            for (int64_t i = 0; i < ho; i++, o += out_row_bytes) {
                if (rs[i] < 0) {
                    memset(o, 0, out_row_bytes);
                    continue;
                }
                const char *row = img + (int64_t)rs[i] * (int64_t)row_bytes;
                for (int64_t k = 0; k < runs; k++) {
                    char *to = o + (int64_t)start[k] * size;
                    if (from[k] < 0)
                        memset(to, 0, (size_t)length[k] * size);
                    else
                        memcpy(to, row + (int64_t)from[k] * size, (size_t)length[k] * size);
                }
            }
            stream_out(out, plane, ho * out_row_bytes);
        }
    }
    stream_fence();
    return 0;
}

/* line[j] = wa * a[j] + wb * b[j] for the two source rows of an output row (NULL: a zero tap). */
#define BLEND_ROWS(NAME, T)                                                                       \
    static void NAME(float *restrict line, const T *restrict a, const T *restrict b, float wa,   \
                     float wb, int64_t w) {                                                       \
        if (a && b)                                                                               \
            for (int64_t j = 0; j < w; j++) line[j] = wa * (float)a[j] + wb * (float)b[j];        \
        else if (a)                                                                               \
            for (int64_t j = 0; j < w; j++) line[j] = wa * (float)a[j];                           \
        else if (b)                                                                               \
            for (int64_t j = 0; j < w; j++) line[j] = wb * (float)b[j];                           \
        else                                                                                      \
            memset(line, 0, (size_t)w * sizeof(float));                                           \
    }
BLEND_ROWS(blend_rows_u8, uint8_t)
BLEND_ROWS(blend_rows_f32, float)

/* Round half to even (as torch.round) and clamp: a blend of uint8 pixels and zeros cannot leave
   [0, 255], but float rounding may step a hair outside. */
static inline uint8_t to_u8(float v) {
    v = rintf(v);
    return (uint8_t)(v < 0.f ? 0.f : (v > 255.f ? 255.f : v));
}

/* The column half of the resampling, out[j] = w0[j] * line[c0[j]] + w1[j] * line[c1[j]], for every
   output row of a sample. Taps -1 and w read the zeros around the line. With AVX-512 each chunk of
   16 output columns loads the 32-float window of the line its taps fall in and picks them with
   two permutes (no per-pixel gathers); a sample whose chunks span more (a downscale by more than
   about 2x) takes the scalar loop. */
#define LANES 16
typedef struct {
    int64_t wo;
    const int32_t *c0, *c1;
    const float *w0, *w1;
    int simd;
    int32_t base[MAX_WIDTH / LANES + 1], rel0[MAX_WIDTH + LANES], rel1[MAX_WIDTH + LANES];
} Columns;

static void plan_columns(Columns *p, int64_t wo, const int32_t *c0, const int32_t *c1, const float *w0,
                         const float *w1) {
    p->wo = wo, p->c0 = c0, p->c1 = c1, p->w0 = w0, p->w1 = w1, p->simd = 0;
#if defined(__AVX512F__)
    p->simd = 1;
    for (int64_t j0 = 0, q = 0; j0 < wo; j0 += LANES, q++) {
        int32_t lo = INT32_MAX, hi = INT32_MIN;
        for (int64_t j = j0; j < j0 + LANES && j < wo; j++) {
            lo = c0[j] < lo ? c0[j] : lo, lo = c1[j] < lo ? c1[j] : lo;
            hi = c0[j] > hi ? c0[j] : hi, hi = c1[j] > hi ? c1[j] : hi;
        }
        if (hi - lo >= 2 * LANES) {
            p->simd = 0;
            return;
        }
        p->base[q] = lo;
        for (int64_t j = j0; j < j0 + LANES; j++) {
            p->rel0[j] = j < wo ? c0[j] - lo : 0;
            p->rel1[j] = j < wo ? c1[j] - lo : 0;
        }
    }
#endif
}

#if defined(__AVX512F__)
#include <immintrin.h>

static inline __m512 blend_chunk(const Columns *p, const float *line, int64_t j, int64_t q, __mmask16 m) {
    const float *win = line + p->base[q];
    __m512 lo = _mm512_loadu_ps(win), hi = _mm512_loadu_ps(win + LANES);
    __m512 a = _mm512_permutex2var_ps(lo, _mm512_loadu_si512(p->rel0 + j), hi);
    __m512 b = _mm512_permutex2var_ps(lo, _mm512_loadu_si512(p->rel1 + j), hi);
    return _mm512_fmadd_ps(_mm512_maskz_loadu_ps(m, p->w0 + j), a,
                           _mm512_mul_ps(_mm512_maskz_loadu_ps(m, p->w1 + j), b));
}

static inline __mmask16 lanes_left(int64_t left) {
    return left >= LANES ? (__mmask16)0xFFFF : (__mmask16)((1u << left) - 1);
}
#endif

static void blend_columns_f32(float *restrict out, const float *restrict line, const Columns *p) {
#if defined(__AVX512F__)
    if (p->simd) {
        for (int64_t j = 0, q = 0; j < p->wo; j += LANES, q++) {
            __mmask16 m = lanes_left(p->wo - j);
            _mm512_mask_storeu_ps(out + j, m, blend_chunk(p, line, j, q, m));
        }
        return;
    }
#endif
    for (int64_t j = 0; j < p->wo; j++) out[j] = p->w0[j] * line[p->c0[j]] + p->w1[j] * line[p->c1[j]];
}

static void blend_columns_u8(uint8_t *restrict out, const float *restrict line, const Columns *p) {
#if defined(__AVX512F__)
    if (p->simd) {
        for (int64_t j = 0, q = 0; j < p->wo; j += LANES, q++) {
            __mmask16 m = lanes_left(p->wo - j);
            __m512i v = _mm512_cvtps_epi32(blend_chunk(p, line, j, q, m));  /* rounds half to even */
            _mm512_mask_cvtusepi32_storeu_epi8(out + j, m, _mm512_max_epi32(v, _mm512_setzero_si512()));
        }
        return;
    }
#endif
    for (int64_t j = 0; j < p->wo; j++) out[j] = to_u8(p->w0[j] * line[p->c0[j]] + p->w1[j] * line[p->c1[j]]);
}

/* Separable bilinear: out[n, c, i, j] = sum over row taps a and column taps b of
   row_w_a[n, i] * col_w_b[n, j] * x[n, c, row_a[n, i], col_b[n, j]], where a tap outside the image
   (index -1, or H for rows and W for columns) reads zero. Each output row first blends its two
   source rows into a line (vectorised over the width), then each output pixel blends two entries
   of the line. `is_uint8`: uint8 in and out (rounded); otherwise float32 in and out. */
int augment_bilinear(const void *src, void *dst, int is_uint8, int64_t n, int64_t c, int64_t h, int64_t w,
                     int64_t ho, int64_t wo, const int32_t *row0, const int32_t *row1, const float *row_w0,
                     const float *row_w1, const int32_t *col0, const int32_t *col1, const float *col_w0,
                     const float *col_w1) {
    static _Thread_local Columns plan;  /* 33 KB: off the stack of the caller's thread */
    float buffer[MAX_WIDTH + 2 * LANES + 1];
    float *line = buffer + 1;  /* line[-1] and line[w..w+2*LANES) stay zero: the outside taps and windows */
    if (w > MAX_WIDTH || wo > MAX_WIDTH) return -1;
    memset(buffer, 0, sizeof(buffer));
    const int64_t elem = is_uint8 ? 1 : (int64_t)sizeof(float);
    for (int64_t s = 0; s < n; s++) {
        const int32_t *r0 = row0 + s * ho, *r1 = row1 + s * ho;
        const float *rw0 = row_w0 + s * ho, *rw1 = row_w1 + s * ho;
        plan_columns(&plan, wo, col0 + s * wo, col1 + s * wo, col_w0 + s * wo, col_w1 + s * wo);
        for (int64_t ch = 0; ch < c; ch++) {
            const char *img = (const char *)src + (s * c + ch) * h * w * elem;
            char *out = (char *)dst + (s * c + ch) * ho * wo * elem, *o = plane_for(out, (size_t)(ho * wo * elem));
            char *const plane = o;
            /* the next plane of the block, ahead of use: hardware prefetchers lose the stream between planes */
            const char *next = img + h * w * elem;
            const int64_t plane_bytes = h * w * elem, per_row = (plane_bytes / 64 + ho - 1) / ho;
            int64_t ahead = (s + 1 < n || ch + 1 < c) ? 0 : plane_bytes;
            for (int64_t i = 0; i < ho; i++, o += wo * elem) {
                for (int64_t k = 0; k < per_row && ahead < plane_bytes; k++, ahead += 64) __builtin_prefetch(next + ahead);
                const char *a = r0[i] < 0 || r0[i] >= h ? NULL : img + (int64_t)r0[i] * w * elem;
                const char *b = r1[i] < 0 || r1[i] >= h ? NULL : img + (int64_t)r1[i] * w * elem;
                if (is_uint8) {
                    blend_rows_u8(line, (const uint8_t *)a, (const uint8_t *)b, rw0[i], rw1[i], w);
                    blend_columns_u8((uint8_t *)o, line, &plan);
                } else {
                    blend_rows_f32(line, (const float *)a, (const float *)b, rw0[i], rw1[i], w);
                    blend_columns_f32((float *)o, line, &plan);
                }
            }
            stream_out(out, plane, (size_t)(ho * wo * elem));
        }
    }
    stream_fence();
    return 0;
}

/* The width the bilinear kernel's line buffer holds, for the Python side's check. */
int augment_max_width(void) { return MAX_WIDTH; }
