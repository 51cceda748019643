/* A hostile C caller of the generated linear2d library, built with
 * -fsanitize=address,undefined by tests/tests/c_api.rs: every call must come
 * back with a documented status, never read or write out of bounds and
 * never crash. It prints one line per check group and "ok" last; any
 * broken promise prints "FAIL ..." and exits 1, and the sanitizers abort on
 * any bad access. Only the header and its documentation are used. */
#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "linear2d_controller.h"

static int failures = 0;

#define CHECK(cond, ...)                      \
    do {                                      \
        if (!(cond)) {                        \
            printf("FAIL line %d: ", __LINE__); \
            printf(__VA_ARGS__);              \
            printf("\n");                     \
            ++failures;                       \
        }                                     \
    } while (0)

/* A documented status: its name is not UNKNOWN. */
static int documented(linear2d_status s) {
    return strcmp(linear2d_status_name((int)s), "UNKNOWN") != 0;
}

/* A step's status and input: documented, and for a status that computed an
 * input, a finite one inside the box [-1, 1]. */
static void check_step(linear2d_status s, const double u[LINEAR2D_NU], const char *what) {
    CHECK(documented(s), "%s: undocumented status %d", what, (int)s);
    if (s >= LINEAR2D_OPTIMAL && s <= LINEAR2D_INVALID_STATE) {
        CHECK(isfinite(u[0]) && u[0] >= -1.0 && u[0] <= 1.0, "%s: u = %g", what, u[0]);
    }
}

static const double hostile[] = {
    NAN, INFINITY, -INFINITY, 4.9406564584124654e-324, -2.2250738585072014e-308,
    1e308, -1e308, DBL_MAX, 0.0, -0.0, 0.3, -0.5,
};
#define N_HOSTILE (sizeof hostile / sizeof hostile[0])

static void values(linear2d_controller *c) {
    size_t i, j;
    double u[LINEAR2D_NU];
    for (i = 0; i < N_HOSTILE; ++i) {
        for (j = 0; j < N_HOSTILE; ++j) {
            double x[LINEAR2D_NX];
            double r[LINEAR2D_NU];
            x[0] = hostile[i];
            x[1] = hostile[j];
            r[0] = hostile[(i + j) % N_HOSTILE];
            u[0] = 7.0;
            check_step(linear2d_step(c, x, u), u, "step");
            u[0] = 7.0;
            check_step(linear2d_filter(c, x, r, u), u, "filter");
            if (!isfinite(x[0]) || !isfinite(x[1])) {
                u[0] = 7.0;
                CHECK(linear2d_step(c, x, u) == LINEAR2D_INVALID_STATE, "non-finite state accepted");
            }
            if ((i + j) % 5 == 0) {
                CHECK(linear2d_reset(c) == LINEAR2D_OK, "reset");
            }
        }
    }
    printf("values %u\n", (unsigned)(N_HOSTILE * N_HOSTILE));
}

static void settings(linear2d_controller *c) {
    linear2d_settings good, bad;
    CHECK(linear2d_default_settings(&good) == LINEAR2D_OK, "default settings");
    CHECK(linear2d_default_settings(NULL) == LINEAR2D_NULL_POINTER, "default settings, NULL");
    bad = good; bad.tol = NAN;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "tol NaN");
    bad = good; bad.tol = 2.0;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "tol 2");
    bad = good; bad.max_iter = 0;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "max_iter 0");
    bad = good; bad.max_iter = 100000;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "max_iter 1e5");
    bad = good; bad.scp_iters = 0;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "scp_iters 0");
    bad = good; bad.safe_margin = -INFINITY;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "safe_margin -inf");
    bad = good; bad.filter_regularization = NAN;
    CHECK(linear2d_init(c, &bad) == LINEAR2D_INVALID_SETTINGS, "filter_regularization NaN");
    bad = good; bad.split_cold = 7;
    CHECK(documented(linear2d_init(c, &bad)), "a flag of 7");
    CHECK(linear2d_init(c, &good) == LINEAR2D_OK, "good settings");
    printf("settings\n");
}

static void pointers(linear2d_controller *c) {
    double x[LINEAR2D_NX] = {-0.2, -0.5}, u[LINEAR2D_NU] = {7.0};
    double states[LINEAR2D_PLAN_STATES_LEN], inputs[LINEAR2D_PLAN_INPUTS_LEN];
    uint32_t set;
    linear2d_step_info info;
    /* Room for a misaligned array of NX doubles. */
    double raw[LINEAR2D_NX + 1];
    const double *odd = (const double *)((const char *)raw + 1);
    linear2d_controller *odd_c = (linear2d_controller *)((char *)c + 4);
    CHECK(linear2d_step(NULL, x, u) == LINEAR2D_NULL_POINTER, "step, NULL controller");
    CHECK(linear2d_step(c, NULL, u) == LINEAR2D_NULL_POINTER, "step, NULL x");
    CHECK(linear2d_step(c, x, NULL) == LINEAR2D_NULL_POINTER, "step, NULL u");
    CHECK(linear2d_filter(c, x, NULL, u) == LINEAR2D_NULL_POINTER, "filter, NULL u_ref");
    CHECK(linear2d_step(c, odd, u) == LINEAR2D_MISALIGNED, "step, misaligned x");
    CHECK(linear2d_step(odd_c, x, u) == LINEAR2D_MISALIGNED, "step, misaligned controller");
    CHECK(linear2d_init(odd_c, NULL) == LINEAR2D_MISALIGNED, "init, misaligned");
    CHECK(u[0] == 7.0, "an error wrote the input");
    CHECK(linear2d_reset(NULL) == LINEAR2D_NULL_POINTER, "reset, NULL");
    CHECK(linear2d_info(c, NULL) == LINEAR2D_NULL_POINTER, "info, NULL");
    CHECK(linear2d_info(NULL, &info) == LINEAR2D_NULL_POINTER, "info, NULL controller");
    CHECK(linear2d_plan(NULL, states, inputs, &set) == LINEAR2D_NULL_POINTER, "plan, NULL controller");
    CHECK(linear2d_model_step(NULL, u, states) == LINEAR2D_NULL_POINTER, "model_step, NULL");
    CHECK(linear2d_safe_margin(NULL, states, NULL) == LINEAR2D_NULL_POINTER, "safe_margin, NULL");
    CHECK(linear2d_init(NULL, NULL) == LINEAR2D_NULL_POINTER, "init, NULL");
    /* After a reset there is no plan; a step makes one again. */
    CHECK(linear2d_reset(c) == LINEAR2D_OK, "reset");
    CHECK(linear2d_plan(c, states, inputs, &set) == LINEAR2D_NO_PLAN, "plan after reset");
    check_step(linear2d_step(c, x, u), u, "step after reset");
    CHECK(linear2d_plan(c, states, inputs, &set) == LINEAR2D_OK, "plan after a step");
    CHECK(linear2d_plan(c, NULL, NULL, NULL) == LINEAR2D_OK, "plan, nothing asked");
    printf("pointers\n");
}

static void moved(linear2d_controller *c) {
    double x[LINEAR2D_NX] = {-0.2, -0.5}, u[LINEAR2D_NU] = {7.0};
    linear2d_step_info info;
    linear2d_controller *copy = malloc(sizeof *copy);
    CHECK(copy != NULL, "malloc");
    memcpy(copy, c, sizeof *copy);
    CHECK(linear2d_step(copy, x, u) == LINEAR2D_NOT_INITIALIZED, "step on a copy");
    CHECK(linear2d_reset(copy) == LINEAR2D_NOT_INITIALIZED, "reset on a copy");
    CHECK(linear2d_info(copy, &info) == LINEAR2D_NOT_INITIALIZED, "info on a copy");
    CHECK(u[0] == 7.0, "a copy wrote the input");
    /* Garbage storage is not a controller either. */
    memset(copy, 0xA5, sizeof *copy);
    CHECK(linear2d_step(copy, x, u) == LINEAR2D_NOT_INITIALIZED, "step on garbage");
    /* The original still works, and a copy initialized in place does too. */
    check_step(linear2d_step(c, x, u), u, "the original after a copy");
    CHECK(linear2d_init(copy, NULL) == LINEAR2D_OK, "init of the copy");
    check_step(linear2d_step(copy, x, u), u, "the re-initialized copy");
    free(copy);
    printf("moved\n");
}

/* One controller per thread, all at once: each runs the same closed loop,
 * and every thread's inputs must equal the sequential run's to the bit. */
#define THREADS 8
#define STEPS 120
typedef struct {
    double u[STEPS];
    int ok;
} run_t;

static void *closed_loop(void *arg) {
    run_t *r = arg;
    linear2d_controller *c = malloc(sizeof *c);
    double x[LINEAR2D_NX] = {-0.2, -0.5}, u[LINEAR2D_NU], next[LINEAR2D_NX];
    int k;
    r->ok = c != NULL && linear2d_init(c, NULL) == LINEAR2D_OK;
    for (k = 0; r->ok && k < STEPS; ++k) {
        linear2d_status s = (k % 4 == 3) ? linear2d_filter(c, x, (const double[]){0.5}, u)
                                         : linear2d_step(c, x, u);
        r->ok = documented(s) && linear2d_model_step(x, u, next) == LINEAR2D_OK;
        r->u[k] = u[0];
        memcpy(x, next, sizeof x);
    }
    free(c);
    return NULL;
}

static void threads(void) {
    run_t sequential, each[THREADS];
    pthread_t t[THREADS];
    int i, k;
    closed_loop(&sequential);
    CHECK(sequential.ok, "the sequential run");
    for (i = 0; i < THREADS; ++i) {
        CHECK(pthread_create(&t[i], NULL, closed_loop, &each[i]) == 0, "pthread_create");
    }
    for (i = 0; i < THREADS; ++i) {
        pthread_join(t[i], NULL);
        CHECK(each[i].ok, "thread %d", i);
        for (k = 0; k < STEPS; ++k) {
            CHECK(memcmp(&each[i].u[k], &sequential.u[k], sizeof(double)) == 0,
                  "thread %d step %d: %.17g against %.17g", i, k, each[i].u[k], sequential.u[k]);
        }
    }
    printf("threads %d\n", THREADS);
}

/* Goals and references: a goal the controller does not have and a
 * reference with NaN or infinity come back as statuses and change nothing;
 * a valid reference is tracked with certified steps, and clearing it goes
 * back to the goal. */
static void goals_and_references(linear2d_controller *c) {
    double x[LINEAR2D_NX] = {-0.2, -0.5}, u[LINEAR2D_NU] = {7.0};
    double xr[LINEAR2D_PLAN_STATES_LEN], ur[LINEAR2D_PLAN_INPUTS_LEN];
    size_t i, k;
    CHECK(linear2d_set_goal(c, LINEAR2D_GOAL_UPPER) == LINEAR2D_OK, "set_goal, the spec's goal");
    CHECK(linear2d_set_goal(c, LINEAR2D_N_GOALS) == LINEAR2D_UNKNOWN_GOAL, "set_goal past the goals");
    CHECK(linear2d_set_goal(c, -1) == LINEAR2D_UNKNOWN_GOAL, "set_goal, negative");
    CHECK(linear2d_set_goal(NULL, 0) == LINEAR2D_NULL_POINTER, "set_goal, NULL");
    for (i = 0; i < LINEAR2D_PLAN_STATES_LEN; ++i) {
        xr[i] = 0.0;
    }
    for (i = 0; i < LINEAR2D_PLAN_INPUTS_LEN; ++i) {
        ur[i] = 0.0;
    }
    for (i = 0; i < N_HOSTILE; ++i) {
        if (isfinite(hostile[i])) {
            continue;
        }
        xr[i % LINEAR2D_PLAN_STATES_LEN] = hostile[i];
        CHECK(linear2d_set_reference(c, xr, ur) == LINEAR2D_INVALID_REFERENCE, "set_reference, %g", hostile[i]);
        xr[i % LINEAR2D_PLAN_STATES_LEN] = 0.0;
        ur[0] = hostile[i];
        CHECK(linear2d_set_reference(c, xr, ur) == LINEAR2D_INVALID_REFERENCE, "set_reference, u %g", hostile[i]);
        ur[0] = 0.0;
    }
    CHECK(linear2d_set_reference(c, NULL, ur) == LINEAR2D_NULL_POINTER, "set_reference, NULL x_ref");
    CHECK(linear2d_set_reference(c, xr, NULL) == LINEAR2D_NULL_POINTER, "set_reference, NULL u_ref");
    CHECK(linear2d_set_reference(NULL, xr, ur) == LINEAR2D_NULL_POINTER, "set_reference, NULL controller");
    /* The origin as a reference, from a state beside it. */
    CHECK(linear2d_set_reference(c, xr, ur) == LINEAR2D_OK, "set_reference");
    for (k = 0; k < 5; ++k) {
        linear2d_status s = linear2d_step(c, x, u);
        check_step(s, u, "step with a reference");
        CHECK(LINEAR2D_STATUS_IS_CERTIFIED(s), "step with a reference: status %d", (int)s);
    }
    CHECK(linear2d_clear_reference(c) == LINEAR2D_OK, "clear_reference");
    CHECK(linear2d_clear_reference(NULL) == LINEAR2D_NULL_POINTER, "clear_reference, NULL");
    check_step(linear2d_step(c, x, u), u, "step after clear_reference");
    printf("goals and references\n");
}

int main(void) {
    linear2d_controller *c = malloc(sizeof *c);
    if (c == NULL) {
        return 2;
    }
    CHECK(linear2d_init(c, NULL) == LINEAR2D_OK, "init");
#ifdef HOSTILE_CANARY
    {
        /* The canary: arrays shorter than the header says, so the library
         * reads and writes past them. Built against an instrumented
         * library, the sanitizer must stop the program here. */
        double tiny[1] = {0.0};
        linear2d_safe_margin(tiny, tiny, NULL);
        printf("canary survived\n");
    }
#endif
    values(c);
    settings(c);
    pointers(c);
    moved(c);
    goals_and_references(c);
    threads();
    free(c);
    if (failures) {
        printf("%d failures\n", failures);
        return 1;
    }
    printf("ok\n");
    return 0;
}
