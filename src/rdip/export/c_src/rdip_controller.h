/* rdip_controller.h: the transition controller in portable C99, on the tables of
 * rdip_tables.{h,c} (written next to it by `rdip export --format c`). Copied by the exporter
 * from the rdip package (src/rdip/export/c_src); docs/reference/deployment.md, "The C controller".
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
 * rdip_ctrl_t (3,148 bytes on x86-64 plus 4 x RDIP_MAX_DIR for the parameter estimate; static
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

/* The state rdip_ctrl_t (rdip_fault_t, rdip_arm_t), the modes RDIP_MODE_* and the fault
 * reasons RDIP_FAULT_*: generated from their one description, rdip.export.c_interface, which
 * the Python bindings read too. */
#include "rdip_controller_types.h"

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
