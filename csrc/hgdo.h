/*
 * hgdo.h - public interface of the hgdo flight-control core.
 *
 * High-gain disturbance observer (HGDO) + sliding mode control (SMC) + motor mixer for a
 * Crazyflie-class quadrotor, after Izadi & Faieghi, "High-Gain Disturbance Observer for Robust
 * Trajectory Tracking of Quadrotors". The equations follow design/SPEC.md, which resolves the
 * paper's errata (gain signs, the b(eta) y-row, the mixer, the discretisation).
 *
 * This header is the single source of truth for C callers, the firmware adapter and the Python
 * bindings (cffi reads the block between the HGDO_CDEF markers). Rules for that block: plain
 * typedefs, fixed-width integers and float, no enum-typed fields (enums are 1 byte on the
 * Cortex-M4 build and 4 on x86-64), constants as enumerators.
 *
 * Units are SI throughout: m, m/s, rad, rad/s, N, N m, s. World frame z up, body x forward,
 * y left, z up. eta = [phi, theta, psi] = ZYX Euler roll, pitch, yaw.
 *
 * Memory: the caller owns every struct; the core has no heap and no mutable statics, so any
 * number of independent controllers can run side by side.
 */
#ifndef HGDO_H
#define HGDO_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* HGDO_CDEF_BEGIN */

/* Layout version: bump whenever a public struct changes (checked by the bindings). */
enum { HGDO_LAYOUT_VERSION = 7 };

/** Status codes returned by every function (0 = success, negative = error). */
enum {
    HGDO_OK = 0,
    HGDO_ERR_NULL = -1,          /**< a required pointer was NULL */
    HGDO_ERR_PARAM = -2,         /**< a parameter is invalid; hgdo_params_check names it */
    HGDO_ERR_INPUT = -3,         /**< NaN/Inf in the measurement or setpoint, or bad mode */
    HGDO_ERR_OUTPUT = -4,        /**< the computed command was not finite (held / zeroed) */
    HGDO_ERR_DT = -5             /**< a step or rate gave dt <= 0 or a non-finite dt */
};

/** Disturbance estimator used by both loops (params.observer), time constant eps1/eps2. */
enum {
    HGDO_OBSERVER_OFF = 0,       /**< SMC only: dhat = 0 in the law (the paper's "SMC") */
    HGDO_OBSERVER_HGDO = 1,      /**< high-gain disturbance observer, SPEC 3 */
    HGDO_OBSERVER_UDE = 2,       /**< first-order UDE (SPEC 8), derivative-free state
                                      z = x - tau dhat, consistent start (dhat(0) = 0) */
    HGDO_OBSERVER_UDE_PAPER = 3, /**< the same UDE started at z(0) = 0, i.e. dhat(0) = x(0)/tau:
                                      the start-up overshoot the paper shows */
    HGDO_OBSERVER_ESO = 4        /**< extended-state observer with a second-order disturbance
                                      model (estimates d and d'), triple pole at 1/eps: the
                                      stand-in for the paper's Ref. [10] (not its equations) */
};

/** Observer discretisation (params.discretisation). */
enum {
    HGDO_DISC_EXACT = 0,         /**< a = exp(-dt/eps), unit DC gain (default) */
    HGDO_DISC_EULER = 1          /**< forward Euler, for comparison; unstable for dt/eps >= 2 */
};

/** Motor mixer (params.mixer). */
enum {
    HGDO_MIXER_X = 0,            /**< Crazyflie X, firmware motor order, prioritised desaturation */
    HGDO_MIXER_PLUS_PAPER = 1    /**< the paper's "+" mixer, signs corrected (SPEC 5), clip only */
};

/** Setpoint modes (setpoint.mode). */
enum {
    HGDO_MODE_OFF = 0,           /**< null setpoint: zero thrust, reset of all integrating state */
    HGDO_MODE_POSITION = 1,      /**< track position/velocity/acceleration + yaw (full cascade) */
    HGDO_MODE_ATTITUDE = 2       /**< track attitude with a given collective thrust (inner loop) */
};

/** Bits of hgdo_output_t.event_flags. */
enum {
    HGDO_FLAG_OUTER_RAN = 1,       /**< the position loop ran on this tick */
    HGDO_FLAG_INNER_RAN = 2,       /**< the attitude loop and mixer ran on this tick */
    HGDO_FLAG_UZ_FLOOR = 4,        /**< u_z was raised to uz_min */
    HGDO_FLAG_TILT_LIMIT = 8,      /**< the horizontal command was scaled into the tilt cone */
    HGDO_FLAG_THRUST_LIMIT = 16,   /**< the collective thrust command was clamped */
    HGDO_FLAG_RP_DESAT = 32,       /**< mixer scaled roll/pitch torque down */
    HGDO_FLAG_YAW_DESAT = 64,      /**< mixer scaled yaw torque down */
    HGDO_FLAG_THRUST_DESAT = 128,  /**< mixer moved collective thrust to fit the motors */
    HGDO_FLAG_HOLD = 256,          /**< output is the last valid one (bad input / output) */
    HGDO_FLAG_CUT = 512,           /**< motors are zero because of a fault or the OFF mode */
    HGDO_FLAG_DHAT_CLAMP = 1024,   /**< a disturbance estimate was clamped before the law */
    HGDO_FLAG_DEAD_ZONE = 2048     /**< a motor was asked for less than motor_thrust_min_n
                                        (counting 0): it produces 0 */
};

/**
 * Tunable parameters. Set with hgdo_init()/hgdo_set_params(), which validate every field and
 * derive the discrete coefficients once. Arrays of 3 are per axis: x, y, z for the position
 * loop (index 1), phi, theta, psi for the attitude loop (index 2).
 */
typedef struct {
    /* Each field's plausible range for a Crazyflie-class vehicle (5 g .. 1 kg) is given in
       braces; hgdo_params_check rejects anything outside it (NaN, Inf and denormals
       included), then checks the derived coefficients (1/J, 1/mu, wn^2, observer poles, ...)
       and names the field in its message. */
    /* vehicle model used by the controller */
    float mass_kg;                /**< m [kg] {0.005 .. 1} */
    float inertia_kgm2[3];        /**< J = diag(Jx, Jy, Jz) [kg m^2] {1e-7 .. 1e-2 each} */
    float gravity_mps2;           /**< g [m/s^2] {1 .. 20} */
    float arm_length_m;           /**< centre to motor, X mixer: a = arm_length/sqrt(2) [m]
                                       {0.01 .. 0.5} */
    float thrust_to_torque_m;     /**< kappa: yaw torque per newton of rotor thrust [m]
                                       {1e-4 .. 0.1} */
    float motor_thrust_max_n;     /**< maximum thrust of one motor (normalised force 1) [N]
                                       {0.01 .. 20} */
    float motor_thrust_min_n;     /**< dead zone: a motor asked for less produces 0 (the
                                       firmware's THRUST_MIN sends PWM 0); 0 = none [N]
                                       {0 .. 20, < motor_thrust_max_n} */
    float thrust_min_n;           /**< lower clamp of the collective thrust command [N]
                                       {0 .. 80} */
    float thrust_max_n;           /**< upper clamp of the collective thrust command [N]
                                       {0.01 .. 80, > thrust_min_n, <= 4 motor_thrust_max_n} */
    float plus_thrust_coeff;      /**< kT of the "+" mixer [N s^2] {1e-11 .. 1e-5} */
    float plus_torque_coeff;      /**< kQ of the "+" mixer [N m s^2] {1e-13 .. 1e-6} */
    float plus_arm_m;             /**< l of the "+" mixer (the paper's 92 mm) [m] {0.01 .. 0.5} */
    /* sliding mode control, eq:s and eq:u; all gains positive (SPEC 1) */
    float lambda1[3];             /**< sliding-surface slope, position [1/s] {1e-3 .. 1e3} */
    float k1[3];                  /**< switching gain, position [m/s^2] {0 .. 1e3} */
    float gain_l1[3];             /**< L1 (diagonal), position [1/s] {0 .. 1e3} */
    float mu1[3];                 /**< boundary layer of sat(s/mu), position [m/s] {1e-3 .. 1e3} */
    float lambda2[3];             /**< sliding-surface slope, attitude [1/s] {1e-3 .. 1e3} */
    float k2[3];                  /**< switching gain, attitude [rad/s^2] {0 .. 1e4} */
    float gain_l2[3];             /**< L2 (diagonal), attitude [1/s] {0 .. 1e3} */
    float mu2[3];                 /**< boundary layer of sat(s/mu), attitude [rad/s]
                                       {1e-3 .. 1e3} */
    /* outer-loop output shaping, SPEC 4 */
    float uz_min_mps2;            /**< floor of u_z (0.3 g): never command inverted flight [m/s^2]
                                       {0.01 .. 50} */
    float tilt_max_rad;           /**< tilt cone half angle [rad] {0.01 .. 1.4} */
    float ref_wn_radps;           /**< natural frequency of the attitude reference filter [rad/s]
                                       {0.1 .. 1e4} */
    /* observer, SPEC 3 */
    float eps1;                   /**< HGDO time constant, position loop [s] {1e-4 .. 10} */
    float eps2;                   /**< HGDO time constant, attitude loop [s] {1e-4 .. 10} */
    float dhat1_limit_mps2;       /**< clamp of |dhat1| used by the law; 0 = no clamp [m/s^2]
                                       {0 or 1e-3 .. 1e4} */
    float dhat2_limit_radps2;     /**< clamp of |dhat2| used by the law; 0 = no clamp [rad/s^2]
                                       {0 or 1e-3 .. 1e5} */
    float motor_tau_s;            /**< first-order motor model on the applied input; 0 = off [s]
                                       {0 or 1e-4 .. 1} */
    int32_t observer;             /**< HGDO_OBSERVER_* */
    int32_t discretisation;       /**< HGDO_DISC_* (Euler needs eps > dt/2) */
    int32_t mixer;                /**< HGDO_MIXER_* */
    /* scheduling on the caller's tick counter */
    int32_t tick_rate_hz;         /**< rate at which hgdo_step is called (1000 on the firmware)
                                       {1 .. 100000} */
    int32_t outer_rate_hz;        /**< position loop rate; must divide inner_rate_hz (100) */
    int32_t inner_rate_hz;        /**< attitude loop + mixer rate; divides tick_rate_hz (500) */
    int32_t fault_hold_ticks;     /**< ticks the last valid output is held on bad input, then cut
                                       {0 .. tick_rate_hz, i.e. at most 1 s} */
} hgdo_params_t;

/** Measured state, refreshed by the caller before every hgdo_step. */
typedef struct {
    float position_m[3];          /**< x1, world [m] */
    float velocity_mps[3];        /**< x2, world [m/s] */
    float eta_rad[3];             /**< x3 = [phi, theta, psi] [rad] */
    float gyro_radps[3];          /**< body angular rate omega [rad/s]; x4 = H(eta) omega */
} hgdo_measurement_t;

/** What to track. Fields not used by the mode are ignored (but must still be finite). */
typedef struct {
    int32_t mode;                 /**< HGDO_MODE_* */
    float position_m[3];          /**< x1d [m] (POSITION) */
    float velocity_mps[3];        /**< x1d' feed-forward [m/s] (POSITION) */
    float acceleration_mps2[3];   /**< x1d'' feed-forward [m/s^2] (POSITION) */
    float yaw_rad;                /**< psi_d [rad] (POSITION) */
    float eta_rad[3];             /**< [phi_d, theta_d, psi_d] [rad] (ATTITUDE) */
    float thrust_n;               /**< collective thrust [N] (ATTITUDE) */
} hgdo_setpoint_t;

/**
 * What hgdo_step wrote. On ticks where a loop does not run, its fields keep their previous
 * values (the caller owns the struct and should zero it once before the first step); motor
 * commands are always valid, finite and in [0, 1]. On a faulted tick (status != HGDO_OK)
 * motor and the wrench (thrust_n, torque_nm, thrust_cmd_n, torque_cmd_nm) are written with
 * the held or cut values (see hgdo_step); the other fields are then not meaningful.
 */
typedef struct {
    float motor[4];               /**< normalised force per motor F_i/motor_thrust_max, M1..M4 */
    float thrust_n;               /**< collective thrust applied by the mixer [N] */
    float torque_nm[3];           /**< body torque applied by the mixer [N m] */
    float thrust_cmd_n;           /**< collective thrust asked of the mixer [N] */
    float torque_cmd_nm[3];       /**< body torque asked of the mixer, tau = J u2 [N m] */
    float dhat1_mps2[3];          /**< observer estimate of d1 (before the law's clamp) [m/s^2] */
    float dhat2_radps2[3];        /**< observer estimate of d2 (before the law's clamp) [rad/s^2] */
    float s1[3];                  /**< position sliding variable [m/s] */
    float s2[3];                  /**< attitude sliding variable [rad/s] */
    float u1_mps2[3];             /**< position-loop acceleration command after floor/cone */
    float eta_cmd_rad[3];         /**< raw angle command [phi_d, theta_d, psi_d] [rad] */
    float eta_ref_rad[3];         /**< reference filter output x3d [rad] */
    float eta_ref_dot_radps[3];   /**< x3d' [rad/s] */
    float eta_ref_ddot_radps2[3]; /**< x3d'' [rad/s^2] */
    float eta_dot_radps[3];       /**< x4 = H(eta) omega [rad/s] */
    int32_t status;               /**< HGDO_OK or the HGDO_ERR_* of this tick */
    uint32_t event_flags;         /**< HGDO_FLAG_* bits of this tick */
} hgdo_output_t;

/** Discrete observer coefficients, derived once per loop from eps, dt and the kind. */
typedef struct {
    int32_t kind;                 /**< HGDO_OBSERVER_* */
    float a;                      /**< pole: exp(-dt/eps) (exact) or 1 - dt/eps (Euler) */
    float b;                      /**< input gain 1 - a, computed as -expm1(-dt/eps) */
    float c;                      /**< rate-increment gain (1 - a)/dt [1/s] */
    float eps;                    /**< time constant tau = eps [s] */
    float inv_eps;                /**< 1/eps [1/s] */
    float ude_x_new;              /**< UDE: z+ = ude_x_new x+ + ude_x_old x + a z - ude_w w */
    float ude_x_old;
    float ude_w;                  /**< eps b [s] */
    float dt;                     /**< sample time [s] */
    float eso_l1, eso_l2, eso_l3; /**< ESO correction gains: 1 - p^3, 3(1-p)^2(1+p)/(2dt),
                                       (1-p)^3/dt^2 with p = exp(-dt/eps) */
} hgdo_observer_coef_t;

/** State of one three-axis observer. */
typedef struct {
    float dhat[3];                /**< current estimate [m/s^2] or [rad/s^2] */
    float x_prev[3];              /**< rate state x at the previous update */
    float aux[3];                 /**< UDE: z = x - eps dhat; ESO: estimate of x */
    float dhat_rate[3];           /**< ESO: estimate of d' */
    int32_t initialised;          /**< 0 until the first sample (consistent start, dhat = 0);
                                       HGDO_OBSERVER_RESYNC: the next sample re-anchors */
} hgdo_observer_t;

/** hgdo_observer_t.initialised after hgdo_observer_resync. */
enum { HGDO_OBSERVER_RESYNC = 2 };

/** Critically damped second-order reference filter per axis (SPEC 4), stepped exactly. */
typedef struct {
    float phi11, phi12, phi21, phi22; /**< exp(-wn dt) [[1 + wn dt, dt], [-wn^2 dt, 1 - wn dt]] */
    float wn;                     /**< natural frequency [rad/s] */
    float wn_sq;                  /**< wn^2 [1/s^2] */
} hgdo_ref_coef_t;

typedef struct {
    float value[3];               /**< r_f [rad] (yaw kept wrapped to [-pi, pi]) */
    float rate[3];                /**< r_f' [rad/s] */
    int32_t initialised;          /**< 0 until the first sample (starts at the command) */
} hgdo_ref_filter_t;

/** Quantities derived from the parameters once, in hgdo_set_params. */
typedef struct {
    hgdo_observer_coef_t obs1;    /**< position observer at the outer dt */
    hgdo_observer_coef_t obs2;    /**< attitude observer at the inner dt */
    hgdo_ref_coef_t ref;          /**< reference filter at the inner dt */
    float inv_inertia[3];         /**< 1/J [1/(kg m^2)] */
    float f2_coef[3];             /**< (Jy-Jz)/Jx, (Jz-Jx)/Jy, (Jx-Jy)/Jz */
    float inv_mu1[3];             /**< 1/mu1 */
    float inv_mu2[3];             /**< 1/mu2 */
    float tan_tilt_max;           /**< tan(tilt_max) */
    float mix_arm;                /**< a = arm_length/sqrt(2) [m] */
    float inv_4arm;               /**< 1/(4a) [1/m] */
    float inv_4kappa;             /**< 1/(4 kappa) [1/m] */
    float inv_motor_thrust_max;   /**< 1/motor_thrust_max [1/N] */
    float plus_collective_gain;   /**< "+" mixer: 1/(4 kT) [1/(N s^2)] */
    float plus_arm_gain;          /**< "+" mixer: 1/(2 l kT) [1/(N m s^2)] */
    float plus_yaw_gain;          /**< "+" mixer: 1/(4 kQ) [1/(N m s^2)] */
    float plus_kq_over_kt;        /**< "+" mixer: kQ/kT [m] */
    float lag_end;                /**< motor model: exp(-dt_inner/tau), 0 if tau = 0 */
    float lag_mean;               /**< motor model: interval mean weight tau/dt (1 - lag_end) */
    int32_t ticks_per_outer;      /**< tick_rate/outer_rate */
    int32_t ticks_per_inner;      /**< tick_rate/inner_rate */
    float ref_two_wn;             /**< 2 wn of the reference filter [rad/s] (exact) */
    uint32_t dhat1_law_bits;      /**< hgdo_magnitude_bits(dhat1_limit_mps2): the pattern
                                       doubled, the law's clamp test */
    uint32_t dhat2_law_bits;      /**< the same of dhat2_limit_radps2 */
} hgdo_derived_t;

/** One controller instance: parameters, derived coefficients and all mutable state. */
typedef struct {
    hgdo_params_t params;
    hgdo_derived_t derived;
    hgdo_observer_t obs1;         /**< translational HGDO on x2 */
    hgdo_observer_t obs2;         /**< rotational HGDO on x4 */
    hgdo_ref_filter_t ref;        /**< attitude reference filter */
    float thrust_cmd_n;           /**< collective thrust command held between outer ticks [N] */
    float eta_cmd_rad[3];         /**< angle command held between outer ticks [rad] */
    int32_t have_outer_cmd;       /**< 0 until the outer loop produced a command */
    float applied_thrust_n;       /**< mixer-applied thrust of the last inner tick [N] */
    float applied_torque_nm[3];   /**< mixer-applied torque of the last inner tick [N m] */
    float model_thrust_n;         /**< motor-model state of the applied thrust [N] */
    float model_torque_nm[3];     /**< motor-model state of the applied torque [N m] */
    float accel_sum_mps2[3];      /**< sum over inner ticks of b(eta) T/m since the outer tick */
    int32_t accel_count;          /**< inner ticks summed into accel_sum_mps2 */
    int32_t model_initialised;    /**< 0 until the first inner tick: the motor model then
                                       starts at the applied wrench (no start-up dip) */
    float last_motor[4];          /**< last valid motor command */
    float held_thrust_n;          /**< last valid wrench, held with the motors on a fault: */
    float held_torque_nm[3];      /**<   out->thrust_n, torque_nm, */
    float held_thrust_cmd_n;      /**<   thrust_cmd_n, */
    float held_torque_cmd_nm[3];  /**<   torque_cmd_nm */
    int32_t fault_ticks;          /**< consecutive ticks with bad input or output */
} hgdo_controller_t;

/** Fill p with a preset: 0 = "paper" (SPEC 7, Table 1), 1 = "crazyflie" (firmware constants). */
enum { HGDO_PRESET_PAPER = 0, HGDO_PRESET_CRAZYFLIE = 1 };
int32_t hgdo_params_preset(hgdo_params_t *p, int32_t preset);

/**
 * Validate p. Returns HGDO_OK or HGDO_ERR_PARAM; on error, if message is not NULL, writes
 * (NUL-terminated, truncated to message_size) the offending field and why, e.g.
 * "eps1: must be finite and > 0".
 */
int32_t hgdo_params_check(const hgdo_params_t *p, char *message, uint32_t message_size);

/** Validate p, copy it into c, derive coefficients and reset all state. */
int32_t hgdo_init(hgdo_controller_t *c, const hgdo_params_t *p);

/**
 * Replace the parameters of a running controller. Observer estimates, filter states and held
 * commands are kept (so a gain change in flight is bumpless); an observer whose kind, time
 * constant or discretisation changes starts its new internal state from its current estimate
 * (UDE: z = x - eps dhat; ESO: x estimate = x, d' = 0), so the estimate does not jump. A state
 * that is not finite (only possible if written from outside) is reset. On error nothing
 * changes.
 */
int32_t hgdo_set_params(hgdo_controller_t *c, const hgdo_params_t *p);

/** Reset every integrating state and the held output to their start values (as after
    hgdo_init). */
void hgdo_reset(hgdo_controller_t *c);

/** 1 if every mutable float of c's state is finite (and c is not NULL), else 0. */
int32_t hgdo_state_finite(const hgdo_controller_t *c);

/** What hgdo_step reads of its inputs on a tick (hgdo_step_reads). */
typedef enum {
    HGDO_READS_MODE = 0,     /**< setpoint.mode only: a steady position-mode tick, no loop due */
    HGDO_READS_ATTITUDE = 1, /**< the mode, measurement.eta_rad and gyro_radps: a steady
                                  position-mode tick with only the inner loop due */
    HGDO_READS_ALL = 2       /**< every field of the measurement and the setpoint */
} hgdo_reads_t;

/**
 * What hgdo_step(c, m, sp, tick, out) will read, given sp->mode and c's state before the step:
 * with mode POSITION, no fault pending (the last tick was valid) and an attitude command held
 * (a position-mode tick ran since init/reset/cut/off), a tick where neither loop is due reads
 * only the mode and one where only the inner loop is due reads the mode and the attitude
 * measurement; every other tick (outer ticks, attitude mode, the first tick, every tick of a
 * fault and the tick after it) reads every field. hgdo_step checks exactly what it reads: a bad
 * field a tick does not read cannot reach the motors or the state, and the next tick that
 * reads it faults (at the default rates up to 9 ms later for a position or setpoint field,
 * 1 ms for the attitude). A caller converting its inputs (the firmware adapter) may skip what
 * is not read. HGDO_READS_ALL for a NULL c.
 */
uint32_t hgdo_step_reads(const hgdo_controller_t *c, int32_t mode, uint32_t tick);

/**
 * The input check of hgdo_step with a reason: HGDO_OK, or HGDO_ERR_INPUT (HGDO_ERR_NULL for a
 * NULL m or sp) with message naming the first invalid field, e.g.
 * "measurement.position_m[0]: |1.00e+30| > 1e4 limit" or "setpoint.mode: unknown mode 7".
 * hgdo_input_check checks every field (what hgdo_step accepts on a tick that reads all);
 * hgdo_input_check_reads only what a tick with that hgdo_reads_t reads (the mode always): it
 * accepts exactly what hgdo_step accepts on such a tick.
 */
int32_t hgdo_input_check(const hgdo_measurement_t *m, const hgdo_setpoint_t *sp, char *message,
                         uint32_t message_size);
int32_t hgdo_input_check_reads(const hgdo_measurement_t *m, const hgdo_setpoint_t *sp,
                               uint32_t reads, char *message, uint32_t message_size);

/**
 * One tick of the caller's tick_rate_hz clock. tick is the caller's tick counter (the
 * firmware's stabilizerStep). Per tick, in this order (SPEC 6):
 *  - input check of what the tick reads (hgdo_step_reads): any non-finite field, a magnitude
 *    above its HGDO_LIMIT_* or an unknown mode -> status HGDO_ERR_INPUT
 *    (hgdo_input_check_reads says which field). Fault handling, the same
 *    for HGDO_ERR_OUTPUT (a non-finite motor command, wrench or observer state, after which
 *    every integrating state is restarted at once):
 *      hold: for fault ticks 1 .. fault_hold_ticks the last valid motors AND the last valid
 *        wrench (thrust_n, torque_nm, thrust_cmd_n, torque_cmd_nm) are output, flag HOLD;
 *        on bad input the observers and filters are left untouched;
 *      cut: from fault tick fault_hold_ticks + 1 on, motors and wrench are 0 (flag CUT), and
 *        every integrating state (observers, reference filter, held commands, motor model,
 *        applied-acceleration sum) is restarted as by hgdo_reset;
 *      recovery: the first valid tick after a cut runs as the first tick after hgdo_init
 *        (motors, wrench and state are those of a fresh controller fed the same inputs from
 *        that tick on; position mode runs its loop at once); the first valid tick after a
 *        hold continues from the kept state, each observer re-anchoring at its next sample
 *        (hgdo_observer_resync). No tick stores a non-finite value in the state;
 *  - mode OFF -> zero motors, hgdo_reset;
 *  - outer tick (tick % ticks_per_outer == 0, POSITION mode): HGDO1 update with the applied
 *    acceleration b(eta) T_app/m averaged over the inner ticks since the last outer tick,
 *    SMC1, u_z floor, tilt cone, angle extraction, thrust;
 *  - inner tick (tick % ticks_per_inner == 0): x4 = H(eta) omega, HGDO2 update with the torque
 *    applied on the last inner tick, reference filter, SMC2, tau = J u2, mixer (with the
 *    motor dead zone), remember the applied thrust/torque; the observers' motor model starts
 *    at the first applied wrench after init/reset/cut (no start-up dip).
 * Skipped ticks leave out unchanged except status and event_flags. Returns out->status.
 */
int32_t hgdo_step(hgdo_controller_t *c, const hgdo_measurement_t *m, const hgdo_setpoint_t *sp,
                  uint32_t tick, hgdo_output_t *out);

/**
 * hgdo_step of a tick whose hgdo_step_reads(c, HGDO_MODE_POSITION, tick) is
 * HGDO_READS_ATTITUDE, for a caller that has just found so (the firmware adapter, on the
 * steady inner-only ticks of position mode): the same checks, outputs and state as
 * hgdo_step(c, m, sp, tick, out) with sp->mode POSITION (which reads nothing else of sp),
 * without the NULL tests and the schedule that hgdo_step would work out again. c, m and out
 * must not be NULL. Any other tick needs hgdo_step: this one runs the inner loop alone (no
 * mode, outer loop or resync after a fault), whatever the tick and the state.
 */
int32_t hgdo_step_steady_inner(hgdo_controller_t *c, const hgdo_measurement_t *m,
                               hgdo_output_t *out);

/**
 * Run n consecutive ticks, tick[i] = first_tick + i, on arrays of inputs; outputs[i] is the
 * output struct after tick i. outputs[0] must hold the output before the batch (zeros for a
 * fresh controller): ticks that skip a loop carry the previous values forward, as hgdo_step
 * does. Returns the number of ticks whose status was not HGDO_OK, or -1 for a NULL pointer.
 */
int32_t hgdo_run_batch(hgdo_controller_t *c, const hgdo_measurement_t *m,
                       const hgdo_setpoint_t *sp, uint32_t first_tick, uint32_t n,
                       hgdo_output_t *outputs);

/* ---- module-level API (used by the composite step; exposed for tests and benchmarks) ---- */

/**
 * Coefficients of one observer of the given kind (HGDO_OBSERVER_*) and discretisation
 * (HGDO_DISC_*, used by the HGDO; the UDE shares its exact pole, the ESO is discrete by
 * construction). HGDO_ERR_DT if dt <= 0, HGDO_ERR_PARAM if eps <= 0 or a code is unknown.
 */
int32_t hgdo_observer_coef(hgdo_observer_coef_t *k, int32_t kind, float eps_s, float dt_s,
                           int32_t method);

/** Reset to "no sample yet". */
void hgdo_observer_reset(hgdo_observer_t *o);

/**
 * After a gap in the samples: the next update only re-anchors the observer at its sample x
 * (x_prev = x; the UDE's z = x - eps dhat, the ESO's x estimate = x), keeping dhat (and the
 * ESO's d'), so the change of x across the gap is not read as a disturbance. No effect on an
 * observer without a sample.
 */
void hgdo_observer_resync(hgdo_observer_t *o);

/**
 * Feed sample x (rate state now) and w (known model part, held over the interval that ends
 * now). The first call only stores x (dhat stays 0: consistent start; x(0)/eps for
 * HGDO_OBSERVER_UDE_PAPER). HGDO: eq:gamma/eq:gammaDot in the incremental form of SPEC 3,
 * dhat+ = a dhat + b w + c (x - x_prev); UDE and ESO: see hgdo_observer.c.
 */
void hgdo_observer_update(hgdo_observer_t *o, const hgdo_observer_coef_t *k, const float x[3],
                          const float w[3]);

/** Reference filter coefficients; HGDO_ERR_DT if dt <= 0, HGDO_ERR_PARAM if wn <= 0. */
int32_t hgdo_ref_coef(hgdo_ref_coef_t *k, float wn_radps, float dt_s);

/** Step the filter one interval towards cmd; writes r_f, r_f', r_f''. Index 2 is wrapped. */
void hgdo_ref_step(hgdo_ref_filter_t *f, const hgdo_ref_coef_t *k, const float cmd[3],
                   float value[3], float rate[3], float accel[3]);

/**
 * X mixer with prioritised desaturation (SPEC 5): keeps every motor in [0, fmax]; gives up
 * roll/pitch authority only when it alone cannot fit, then yaw, then moves the collective.
 * A motor whose force is below motor_thrust_min_n is set to 0 (it produces nothing). Writes
 * normalised motor commands and the thrust/torque the produced forces apply; returns
 * HGDO_FLAG_*_DESAT and HGDO_FLAG_DEAD_ZONE.
 */
uint32_t hgdo_mix_x(const hgdo_controller_t *c, float thrust_n, const float torque_nm[3],
                    float motor[4], float *thrust_applied_n, float torque_applied_nm[3]);

/** The paper's "+" mixer (corrected signs), motors clipped to [0, fmax], the same dead zone. */
uint32_t hgdo_mix_plus(const hgdo_controller_t *c, float thrust_n, const float torque_nm[3],
                       float motor[4], float *thrust_applied_n, float torque_applied_nm[3]);

/**
 * Position loop alone (SPEC 4, eq:s, eq:u, eq:u3): from the measurement, the setpoint and the
 * estimate the law uses, writes out->s1, u1_mps2, eta_cmd_rad, thrust_cmd_n. Returns flags.
 * A yaw setpoint beyond +-128 rad (hgdo_sincosf's domain; hgdo_step limits it to 100) gives
 * NaN roll and pitch commands.
 */
uint32_t hgdo_smc_position(const hgdo_controller_t *c, const hgdo_measurement_t *m,
                           const hgdo_setpoint_t *sp, const float dhat1_mps2[3],
                           hgdo_output_t *out);

/**
 * Attitude loop alone (eq:s, eq:u): from eta, x4 = eta', the filtered reference and the
 * estimate the law uses, writes out->s2 and torque_cmd_nm = J u2.
 */
void hgdo_smc_attitude(const hgdo_controller_t *c, const float eta_rad[3],
                       const float eta_dot_radps[3], const float ref_rad[3],
                       const float ref_dot_radps[3], const float ref_ddot_radps2[3],
                       const float dhat2_radps2[3], hgdo_output_t *out);

/** x4 = H(eta) omega (eq:H); cos(theta) is kept away from 0 so the result stays finite.
    sin/cos are the core's hgdo_sincosf: an angle beyond +-128 rad (or NaN/Inf) gives NaN. */
void hgdo_euler_rates(const float eta_rad[3], const float gyro_radps[3], float eta_dot[3]);

/** sizeof of the public structs as compiled into the library, for the bindings' check. */
enum {
    HGDO_STRUCT_PARAMS = 0, HGDO_STRUCT_MEASUREMENT = 1, HGDO_STRUCT_SETPOINT = 2,
    HGDO_STRUCT_OUTPUT = 3, HGDO_STRUCT_CONTROLLER = 4
};
uint32_t hgdo_struct_size(int32_t which);
int32_t hgdo_layout_version(void);

/* HGDO_CDEF_END */

/*
 * The schedule of hgdo_step_reads and the whole step of a mode-only tick, inline for a caller
 * on the vehicle's every-tick path (the firmware adapter): hgdo_step and hgdo_step_reads run
 * this same code. c must not be NULL.
 */
#if defined(__GNUC__)
#define HGDO_HEADER_INLINE static inline __attribute__((always_inline))
#else
#define HGDO_HEADER_INLINE static inline
#endif

/* The schedule part of hgdo_reads_of: what a tick of steady position-mode flight (no fault
   pending, an attitude command held) reads. */
HGDO_HEADER_INLINE uint32_t hgdo_reads_of_steady(const hgdo_controller_t *c, uint32_t tick)
{
    if (tick % (uint32_t)c->derived.ticks_per_inner != 0u) {
        return HGDO_READS_MODE; /* not an inner tick, so not an outer one either */
    }
    return (tick % (uint32_t)c->derived.ticks_per_outer == 0u) ? HGDO_READS_ALL
                                                                : HGDO_READS_ATTITUDE;
}

HGDO_HEADER_INLINE uint32_t hgdo_reads_of(const hgdo_controller_t *c, int32_t mode, uint32_t tick)
{
    if (mode != HGDO_MODE_POSITION || c->fault_ticks != 0 || !c->have_outer_cmd) {
        return HGDO_READS_ALL;
    }
    return hgdo_reads_of_steady(c, tick);
}

/* hgdo_step of a tick whose hgdo_reads_of is HGDO_READS_MODE: hold the last output. */
HGDO_HEADER_INLINE int32_t hgdo_hold_unread_tick(const hgdo_controller_t *c, hgdo_output_t *out)
{
    out->motor[0] = c->last_motor[0];
    out->motor[1] = c->last_motor[1];
    out->motor[2] = c->last_motor[2];
    out->motor[3] = c->last_motor[3];
    out->status = HGDO_OK;
    out->event_flags = 0u;
    return HGDO_OK;
}

#ifdef __cplusplus
}
#endif

#endif /* HGDO_H */
