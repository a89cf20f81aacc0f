/*
 * The paper's lab experiment through the uavtraj C API: plan once, then fly a closed loop
 * against a first-order plant simulated here, with the obstacle drone circling the lab centre.
 *
 *   lab [SCENARIO.toml] [--duration SECONDS] [--speed FACTOR]
 *
 * SCENARIO defaults to ../../scenarios/lab.toml (relative to examples/c). The loop runs at 60 Hz
 * for --duration simulated seconds (default 20). The background optimizer runs on the wall clock,
 * so the loop sleeps 1/60 s / FACTOR per step (default 1: real time; 2 flies 20 s in 10 s, which
 * doubles the solve latency as seen by the simulation). Prints the minimum clearance and the
 * number of steps in collision; exits 1 on a collision, 2 on an API error.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "uavtraj.h"

#define RATE_HZ 60.0
#define GAIN_K 1.0         /* plant gain K (1/s), as the scenario's uav.gains */
#define OBSTACLE_R 0.5     /* safety radius, as the scenario's obstacle */
#define CIRCLE_R 0.5       /* the obstacle's circle about (0, 0, 0.75) */
#define CIRCLE_W 1.0       /* rad/s */
#define GOAL_TOLERANCE 0.05

static int check(UavtrajStatus s, const char *what) {
    if (s != UAVTRAJ_STATUS_OK) {
        fprintf(stderr, "lab: %s failed: %s: %s\n", what, uavtraj_status_name(s),
                uavtraj_last_error());
        return 0;
    }
    return 1;
}

static void obstacle_at(double t, double p[3]) {
    p[0] = CIRCLE_R * cos(CIRCLE_W * t);
    p[1] = CIRCLE_R * sin(CIRCLE_W * t);
    p[2] = 0.75;
}

static double dist(const double a[3], const double b[3]) {
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

static void sleep_s(double s) {
    if (s <= 0.0) return;
    struct timespec ts;
    ts.tv_sec = (time_t)s;
    ts.tv_nsec = (long)((s - (double)ts.tv_sec) * 1e9);
    nanosleep(&ts, NULL);
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    const char *path = "../../scenarios/lab.toml";
    double duration = 20.0, speed = 1.0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--duration") == 0 && i + 1 < argc) {
            duration = atof(argv[++i]);
        } else if (strcmp(argv[i], "--speed") == 0 && i + 1 < argc) {
            speed = atof(argv[++i]);
        } else if (argv[i][0] == '-') {
            fprintf(stderr, "usage: %s [SCENARIO.toml] [--duration S] [--speed F]\n", argv[0]);
            return 2;
        } else {
            path = argv[i];
        }
    }
    if (!(duration > 0.0) || !(speed > 0.0)) {
        fprintf(stderr, "lab: --duration and --speed must be > 0\n");
        return 2;
    }
    printf("uavtraj %s (header %s)\n", uavtraj_version(), UAVTRAJ_VERSION);

    UavtrajPlanner *planner = NULL;
    UavtrajLoop *loop = NULL;
    int rc = 2;
    if (!check(uavtraj_planner_create_from_file(path, &planner), "create planner")) goto done;

    /* The initial plan, before the loop starts. */
    UavtrajStatus st = uavtraj_planner_solve(planner, UAVTRAJ_SOLVE_MODE_COLD);
    if (st != UAVTRAJ_STATUS_OK && st != UAVTRAJ_STATUS_SOLVE_FAILED) {
        check(st, "solve");
        goto done;
    }
    UavtrajResult res;
    if (!check(uavtraj_planner_result(planner, &res), "result")) goto done;
    double margin[1];
    if (!check(uavtraj_planner_clearance(planner, margin, 1), "clearance")) goto done;
    printf("initial plan: %s, T = %.3f s, %d iterations in %.3f s, certified clearance %.3f m\n",
           res.converged ? "converged" : "NOT converged", res.duration, res.iterations,
           res.solve_time_s, margin[0]);
    double times[5], pos[15];
    for (int i = 0; i < 5; i++) times[i] = res.start_time + res.duration * i / 4.0;
    if (!check(uavtraj_planner_sample(planner, times, 5, pos, 15, NULL, 0, NULL, 0), "sample"))
        goto done;
    for (int i = 0; i < 5; i++)
        printf("  x(%.2f) = (%.3f, %.3f, %.3f)\n", times[i], pos[3 * i], pos[3 * i + 1],
               pos[3 * i + 2]);

    if (!check(uavtraj_loop_start(planner, &loop), "loop start")) goto done;

    const double start[3] = {-1.5, -1.5, 0.75}, goal[3] = {1.5, 1.5, 0.75};
    const double *target = goal;
    double x[3] = {start[0], start[1], start[2]};
    const double dt = 1.0 / RATE_HZ, decay = 1.0 - exp(-GAIN_K * dt);
    const long steps = (long)(duration * RATE_HZ + 0.5);
    double min_clearance = INFINITY;
    long collisions = 0, no_plan_steps = 0;
    int legs = 0;
    double wall0 = now_s();
    for (long k = 0; k < steps; k++) {
        double t = k * dt;
        double p[3];
        obstacle_at(t, p);
        double clearance = dist(x, p) - OBSTACLE_R;
        if (clearance < min_clearance) min_clearance = clearance;
        if (clearance < 0.0) collisions++;
        if (dist(x, target) < GOAL_TOLERANCE) {
            legs++;
            target = (target == goal) ? start : goal;
            if (!check(uavtraj_loop_set_goal(loop, target), "set goal")) goto done;
        }
        if (!check(uavtraj_loop_push_observation(loop, t, x, 1, p, NULL), "push")) goto done;
        double u[3];
        bool has_plan = false;
        if (!check(uavtraj_loop_command(loop, t, x, u, &has_plan), "command")) goto done;
        if (!has_plan) no_plan_steps++;
        /* The plant: first-order autopilot, exact over the step. */
        for (int a = 0; a < 3; a++) x[a] += (u[a] - x[a]) * decay;
        /* Pace the loop to the wall clock (scaled by --speed). */
        sleep_s(wall0 + (k + 1) * dt / speed - now_s());
    }
    UavtrajLoopStats stats;
    if (!check(uavtraj_loop_stop(loop), "stop")) goto done;
    if (!check(uavtraj_loop_stats(loop, &stats), "stats")) goto done;
    printf("flew %.1f s (wall %.1f s): %d goals reached, %zu solves (last: %s), %ld steps "
           "without plan\n",
           duration, now_s() - wall0, legs, stats.solves, uavtraj_status_name(stats.last_status),
           no_plan_steps);
    printf("minimum clearance %.3f m, collision steps %ld\n", min_clearance, collisions);
    printf("safety filter %s, %zu dashes\n", stats.safety_filter ? "on" : "off",
           stats.safety_dashes);
    rc = collisions > 0 ? 1 : 0;

done:
    uavtraj_loop_free(loop);
    uavtraj_planner_free(planner);
    return rc;
}
