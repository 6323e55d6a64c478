/* rdip_controller.h: the transition controller in portable C99, on the tables of
 * rdip_tables.{h,c} (written next to it by `rdip export --format c`). Copied by the exporter
 * from the rdip package (src/rdip/export/c_src); docs/deployment.md, "The C controller".
 *
 * What it is: the Python controller rdip.feedback.controller.TransitionController in float
 * arithmetic. Every 1 ms, rdip_ctrl_step(c, k, y, &mode) takes the encoder angles
 * y = (theta, alpha, beta) [rad] of tour step k and returns the arm acceleration command
 * u [rad/s^2]:
 *   estimate  Kalman filter on the error dx = x - x_ref (6 states: angles and rates; the
 *             integral of theta is the controller's own, restarted at each phase change)
 *   delay     with RDIP_DELAY_STEPS = 1 the command computed at step k is applied over
 *             [k+1, k+2): the estimate is predicted one step and the law uses step k+1's
 *             phase (its u_ref, K, u_max; a phase change there restarts the integral)
 *   latency   with RDIP_LATENCY_MAX > 0 (and the delay above) the controller estimates a
 *             command latency of L = 0 .. RDIP_LATENCY_MAX samples beyond it from the arm's
 *             rate changes against the commands (forgotten squared mismatch per L, factor
 *             RDIP_LATENCY_FORGET; the estimate moves where a score falls below
 *             RDIP_LATENCY_SWITCH x the current one's and by more than
 *             RDIP_LATENCY_EVIDENCE), less RDIP_LATENCY_OFFSET (the drive lag's), and
 *             predicts over 1 + L steps: the law is that of step k+1+L
 *             (rdip.feedback.latency)
 *   law       u = u_ref - K (x_hat - x_ref), alpha/beta errors wrapped into [-pi, pi),
 *             saturated at the phase's u_max
 *   friction  in a hold with friction terms (rdip_phase_t.has_friction) the controller
 *             estimates joint 2's Coulomb friction from the filter's corrections of the
 *             pendulum rates while |beta_dot| > RDIP_FRICTION_GATE (forgetting average, factor
 *             1 - RDIP_FRICTION_FORGET per sample, kept >= 0) and adds friction[2] x it x
 *             clip(beta_dot / RDIP_FRICTION_WIDTH, -1, 1) to the law (rdip.feedback.friction)
 *   adaptive  in a transition with adaptive tables (rdip_phase_t.adaptive, not NULL) the
 *             filter also estimates c, the rig's parameter errors along n_dir directions:
 *             after the update c += L_c innov (then projected onto |c| <= bound when the
 *             tables' bound > 0), the law subtracts K_c . c and the prediction adds G c
 *             (rdip_tables.h has the tables; c restarts at zero in each transition, holds
 *             leave it alone)
 *   safety    the supervisor faults when (1) |theta| > theta_max + RDIP_THETA_MARGIN, or the
 *             arm braked from now would stop beyond it (brake look-ahead); (2) a pendulum is
 *             more than RDIP_NEIGHBOURHOOD rad (wrapped) from its reference; (3) an encoder
 *             reads more than its gate from the filter's prediction on RDIP_GATE_SAMPLES
 *             samples running: RDIP_ENCODER_GATE counts, widened with the noise its
 *             innovations show (running RMS, RDIP_ENCODER_SIGMAS x it in quadrature, capped
 *             at RDIP_NOISE_MAX counts RMS); (4) the theta reading stands still while the
 *             commands applied would have turned the arm (frozen encoder); (5) the arm's rate
 *             does not change as the commands applied say for any drive latency of 0 ..
 *             RDIP_DRIVE_LATENCY samples (the drive does not deliver), within RDIP_DRIVE_GATE
 *             widened with the theta encoder's noise. (3)-(5) start after RDIP_GATE_WARMUP
 *             samples; all five are the Python supervisor's, with its constants
 *             (rdip_tables.h).
 *   safe stop from the fault on, the arm is braked to rest: u = -clip(w / RDIP_BRAKE_TAU,
 *             -u_max, u_max) (w: the arm rate predicted to the sample the command applies
 *             over; from the theta encoder, or dead-reckoned from the commands when the theta
 *             encoder is at fault); once |w| < RDIP_REST_RATE on RDIP_REST_SAMPLES samples
 *             running: mode RDIP_MODE_STOPPED, u = 0, drive_enabled = 0 (disable the drive).
 *
 * No allocation, no libm, no globals besides the read-only tables: the state is the caller's
 * rdip_ctrl_t (3,152 bytes on x86-64 plus 4 x RDIP_MAX_DIR for the parameter estimate; static
 * storage on a microcontroller, not the stack).
 * Call rdip_ctrl_step once per step, k = 0, 1, 2, ... without gaps (the supervisor's arm rate
 * is built from consecutive samples).
 */
#ifndef RDIP_CONTROLLER_H
#define RDIP_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#include "rdip_tables.h"

/* The arithmetic: float (a microcontroller's); -DRDIP_REAL_DOUBLE makes it double. RDIP_SIM
 * (with RDIP_REAL_DOUBLE; rdip/experiment/flight/c_loop) is the simulator's build: the tables come at
 * run time and every operation follows the Python controller's, in its order, so the two
 * agree bit for bit (rdip.experiment.flight.compiled). */
#ifdef RDIP_REAL_DOUBLE
typedef double rdip_real;
#else
typedef float rdip_real;
#endif
#if defined(RDIP_SIM) != defined(RDIP_REAL_DOUBLE)
#error "RDIP_SIM and RDIP_REAL_DOUBLE go together (double arithmetic reads double tables)"
#endif

#ifdef RDIP_NO_ESTIMATOR
#error "rdip_controller.c needs the estimator tables: compile rdip_tables.c without RDIP_NO_ESTIMATOR"
#endif

/* Modes (the indices of rdip.experiment.flight.loop.MODES). */
#define RDIP_MODE_HOLD 0
#define RDIP_MODE_TRANSITION 1
#define RDIP_MODE_FAULT 2   /* the step the fault was found */
#define RDIP_MODE_BRAKE 3   /* braking the arm to rest */
#define RDIP_MODE_STOPPED 4 /* at rest: u = 0, disable the drive */

/* Why the supervisor stopped (rdip_fault_t.reason); value[] / detail hold the figures. */
#define RDIP_FAULT_NONE 0
#define RDIP_FAULT_THETA 1      /* |theta| > limit + margin; value[0] = |theta| */
#define RDIP_FAULT_THETA_STOP 2 /* would stop beyond it; value = theta, rate, |stop| */
#define RDIP_FAULT_PENDULUM 3   /* detail 1 alpha, 2 beta; value[0] = |error| [rad] */
#define RDIP_FAULT_ENCODER 4    /* detail = encoder 0..2; value[0] = counts, value[1] =
                                   the gate^2 [counts^2]; samples */
#define RDIP_FAULT_FROZEN 5     /* detail = samples unchanged; value = turned [rad], rate */
#define RDIP_FAULT_DRIVE 6      /* value = rate change measured, commanded [rad/s] at the
                                   closest latency (detail [samples]), the gate^2 */
#define RDIP_FAULT_EXTERNAL 7   /* rdip_ctrl_stop: the caller's (a link, an operator) */

typedef struct {
    int32_t reason;        /* RDIP_FAULT_*; RDIP_FAULT_NONE while there is no fault */
    int32_t step;          /* the step it was found at */
    int32_t phase;         /* its phase (index for rdip_phase_table) */
    int32_t brake_start;   /* the first step the brake command is applied over */
    int32_t at_rest;       /* the step the arm was found at rest; -1 while braking */
    int32_t detail;        /* see RDIP_FAULT_* */
    int32_t samples;       /* RDIP_FAULT_ENCODER: samples running over the gate */
    int32_t rate_source;   /* the brake's arm rate came first from 0 the theta encoder or
                              1 dead reckoning ... */
    int32_t rate_switches; /* ... and switched between the two this often since */
    rdip_real u_max;           /* the brake's limit (the faulted phase's) [rad/s^2] */
    rdip_real theta_limit;     /* theta_max + margin [rad] */
    rdip_real rate_at_fault;   /* [rad/s] */
    rdip_real value[3];
} rdip_fault_t;

/* The drive check reads the rate window's weighted sum and the drive window's sum of the last
 * RDIP_DRIVE_RING steps (its latency hypotheses look up to RDIP_DRIVE_LATENCY steps back). */
#define RDIP_DRIVE_RING (RDIP_DRIVE_WINDOW + RDIP_DRIVE_LATENCY + 1)

typedef struct {
    rdip_real theta[RDIP_HISTORY]; /* ring of readings, newest at theta_head */
    rdip_real u[RDIP_HISTORY];     /* ring of the commands returned, newest at u_head */
    rdip_real s1s[RDIP_DRIVE_RING];  /* ring of the rate window's weighted sums, ... */
    rdip_real sums[RDIP_DRIVE_RING]; /* ... and of the drive window's sums, newest at ring_head */
    int32_t theta_len, theta_head, u_len, u_head, ring_head;
    int32_t k, k_u, steps, run, win, drive, reckoned;
    rdip_real rate, reck_w, reck_theta;
#ifdef RDIP_SIM
    rdip_real s0, s1, drive_sum; /* the Python ArmMonitor's running sums */
#endif
} rdip_arm_t;

/* The latency estimate's scores and the commands in flight: latencies 0 .. RDIP_DRIVE_LATENCY. */
#define RDIP_LATENCY_RING (RDIP_DRIVE_LATENCY + 1)

typedef struct {
    /* For the caller to read (logging): */
    int32_t mode;            /* RDIP_MODE_* */
    int32_t phase;           /* the phase of the last tracked step (rdip_phase_table) */
    int32_t drive_enabled;   /* 0 once stopped */
    rdip_real x_est[RDIP_NX];    /* the state estimate at the last step (after a fault: theta and
                                theta_dot are the brake's) */
    rdip_real x_ref[RDIP_NX];    /* the reference at the last tracked step */
    rdip_fault_t fault;
    /* Settings, set from rdip_tables.h by rdip_ctrl_init (change before the first step): */
    int32_t delay_steps;     /* 0 or 1 */
    int32_t encoder_checks;  /* checks (3)-(5) on (1) or off (0) */
    rdip_real theta_margin, neighbourhood, encoder_gate, brake_tau, rest_rate;
    int32_t latency_max;     /* > 0 (with delay_steps 1): estimate a latency of 0 .. this many
                                samples beyond the known delay and predict over it ... */
    int32_t latency_offset;  /* ... less this many (the drive lag's, which it also sees) */
    /* Internal: */
    rdip_real dx_pred[RDIP_NE], dx7, w, theta, gate[3];
    rdip_real ms[3];       /* the innovations' running mean square [rad^2] ... */
    rdip_real gate2[3];    /* ... the encoder gates^2 from it [rad^2] ... */
    rdip_real drive_gate2; /* ... and the drive gate^2 [(rad/s)^2] */
    int32_t n_noise[3];    /* samples in ms (up to RDIP_NOISE_SAMPLES) */
    int32_t cur, over[3], first_over[3], reckoning, retrust_from, rest;
    rdip_real c_dir[RDIP_MAX_DIR]; /* the parameter errors' estimate c (adaptive tracking) */
    int32_t latency, sent_head;    /* the latency estimate [samples]; the newest in sent, the
                                      commands returned (the last one: applied next) */
    rdip_real lat_score[RDIP_LATENCY_RING], sent[RDIP_LATENCY_RING];
    rdip_real friction;  /* joint 2's Coulomb friction [N m] as the holds estimate it */
    rdip_arm_t arm;
} rdip_ctrl_t;

/* The state before step 0 (settings from rdip_tables.h). */
void rdip_ctrl_init(rdip_ctrl_t *c);

/* Step k: encoder angles y[3] = (theta, alpha, beta) [rad] -> u [rad/s^2]; *mode (if not
 * NULL) = c->mode. */
rdip_real rdip_ctrl_step(rdip_ctrl_t *c, int32_t k, const rdip_real y[3], int *mode);

/* The same from raw encoder counts (angle = count * 2 pi / CPR, CPR of rdip_tables.h). */
rdip_real rdip_ctrl_step_counts(rdip_ctrl_t *c, int32_t k, const int32_t counts[3], int *mode);

/* A fault found outside the controller at step k (a link, an operator): recorded as
 * RDIP_FAULT_EXTERNAL, the arm braked from the next step on. No-op after a fault. */
void rdip_ctrl_stop(rdip_ctrl_t *c, int32_t k);

/* sizeof(rdip_ctrl_t), for bindings that allocate it. */
size_t rdip_ctrl_size(void);

#endif /* RDIP_CONTROLLER_H */
