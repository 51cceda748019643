/* The footprint measurement (tests/tests/footprint.rs writes the rest of
 * this program): each step and filter call runs on a stack painted below
 * the caller, and the lowest byte it changed is its high-water mark. */
#include <pthread.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAXN 32
#define PAINT @PAINT@
/* Below the caller's stack pointer: the x86_64 red zone is left alone. */
#define RED_ZONE 128

struct scenario {
    double x0[MAXN];
    double u_ref[MAXN];
    int steps;
};

typedef int (*step_fn)(void *c, const double *x, double *u);
typedef int (*filter_fn)(void *c, const double *x, const double *u_ref, double *u);

/* One call on a painted stack; returns the bytes it used below the
 * caller's stack pointer (its return address included). */
static __attribute__((noinline)) size_t painted_call(step_fn step, filter_fn filter, void *c,
                                                     const double *x, const double *u_ref,
                                                     double *u) {
    unsigned char *sp;
    __asm__ volatile("mov %%rsp, %0" : "=r"(sp));
    volatile unsigned char *lo = sp - PAINT, *hi = sp - RED_ZONE;
    for (volatile unsigned char *p = lo; p < hi; p++) *p = 0xA5;
    if (step) {
        step(c, x, u);
    } else {
        filter(c, x, u_ref, u);
    }
    volatile unsigned char *q = lo;
    while (q < hi && *q == 0xA5) q++;
    return (size_t)(sp - (unsigned char *)q);
}

#define DECLARE(name)                                                                        \
    size_t name##_storage_size(void);                                                        \
    int name##_default_settings(void *out);                                                  \
    int name##_init(void *c, const void *settings);                                          \
    int name##_step(void *c, const double *x, double *u);                                    \
    int name##_filter(void *c, const double *x, const double *u_ref, double *u);             \
    int name##_model_step(const double *x, const double *u, double *x_next);

/* Every scenario's closed loop, once through the step and once through
 * the filter (with the scenario's reference input, or zero). */
static size_t closed_loops(size_t storage, int (*init)(void *, const void *),
                           int (*settings)(void *), step_fn step, filter_fn filter,
                           int (*model)(const double *, const double *, double *),
                           const struct scenario *s, size_t n, int nx) {
    size_t high = 0;
    void *c = aligned_alloc(64, (storage + 63) / 64 * 64);
    _Alignas(16) unsigned char set[256];
    if (!c || settings(set) != 0) abort();
    for (size_t i = 0; i < n; i++) {
        if (init(c, set) != 0) abort();
        double x[MAXN], u[MAXN], next[MAXN];
        memcpy(x, s[i].x0, sizeof x);
        for (int k = 0; k < s[i].steps; k++) {
            size_t h = painted_call(step, filter, c, x, s[i].u_ref, u);
            if (h > high) high = h;
            if (model(x, u, next) != 0) break;
            memcpy(x, next, (size_t)nx * sizeof(double));
        }
    }
    free(c);
    return high;
}

#define MEASURE(name, nx, count)                                                             \
    do {                                                                                     \
        size_t step_high = closed_loops(name##_storage_size(), name##_init,                  \
                                        name##_default_settings, name##_step, NULL,          \
                                        name##_model_step, name##_scenarios, count, nx);     \
        size_t filter_high = closed_loops(name##_storage_size(), name##_init,                \
                                          name##_default_settings, NULL, name##_filter,      \
                                          name##_model_step, name##_scenarios, count, nx);    \
        printf("%s %zu %zu %zu\n", #name, name##_storage_size(), step_high, filter_high);   \
    } while (0)

