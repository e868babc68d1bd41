/*
 * hgdo_sim.h - closed-loop simulation in C on the host: the firmware adapter
 * (controllerOutOfTree, the code that flies) at 1 kHz against the rigid-body plant of
 * python/hgdo/plant.py.
 *
 * Host only, double precision, never built for the vehicle (it is not part of csrc/). The
 * plant is the same model as plant.py, same equations and same operation order: fixed-step
 * RK4 on (p, v, q, omega), the first-order motor lag integrated exactly (the exponential at
 * the RK4 stage times), linear drag against the wind, external force (world) and torque
 * (body), X or "+" lever arms given as coefficients. Three additions, all off by default:
 *  - ground effect per rotor, Cheeseman-Bennett: T_IGE/T_OGE = 1/(1 - (R/(4 z_i))^2), z_i the
 *    rotor's height above the ground plane, clamped at z_i >= ge_height_min;
 *  - a local wind region (a fan): wind = profile(p) (fan_speed fan_dir + gust[k]), profile =
 *    exp(-r^2/(2 fan_radius^2)) / (1 + a/fan_length) for a >= 0 (a along the jet axis from
 *    fan_origin, r the distance from the axis), 0 behind the fan; p is the position at the
 *    start of the tick, held over it;
 *  - drag acting at a centre of pressure cp_height above the centre of mass (body z), which
 *    turns wind into a body torque [0, 0, h] x (R^T F_drag);
 *  - the vehicle's non-idealities: a motor dead zone (command below thrust_min_per_motor gives
 *    no force), battery sag capping each rotor at a = 1 - sag_per_s t - sag_load mean(u) of
 *    its maximum, a per-motor thrust factor; a first-order lag of the position/velocity
 *    estimate (every tick, before the sampling) and the firmware's two-pole gyro low-pass.
 *
 * Per 1 kHz tick k (the order of hgdo.sim.fly with FirmwareDriver):
 *  1. measurement: position, velocity (the lagged estimate if estimate_tau > 0), Euler angles
 *     sampled every state_hold_ticks ticks (plus noise_pos/vel/eta[k] on those ticks),
 *     gyro = omega + noise_gyro[k] every tick (then low-passed if gyro_lpf_hz > 0);
 *  2. firmware units (hgdo.firmware.fill_state/fill_setpoint): degrees and the legacy pitch
 *     sign, the x,y,z,w quaternion from the measured angles, deg/s, accelerations in g;
 *     setpoint as the high-level commander sends it (x/y/z/yaw modeAbs) or the null setpoint;
 *  3. controllerOutOfTree(control, setpoint, sensors, state, first_tick + k);
 *  4. the firmware's power distribution (hgdo.firmware.power_distribution);
 *  5. the plant steps dt with the motor command, force[k], torque[k], wind[k] (+ fan) held;
 *  6. records after the step, as hgdo.sim.Flight (d1_true/d2_true as plant.py defines them,
 *     with the rotors' nominal thrust/torque, so ground effect shows up in d1/d2).
 */
#ifndef HGDO_SIM_H
#define HGDO_SIM_H

#include <stdint.h>

/* HGDO_SIM_CDEF_BEGIN */
enum { HGDO_SIM_LAYOUT_VERSION = 2 };

/** Plant, environment and measurement configuration (SI units). */
typedef struct {
    double dt;                  /* plant step = controller tick [s] */
    int32_t substeps;           /* RK4 steps per dt (inputs held over dt) */
    double mass;                /* [kg] */
    double inertia[3];          /* Jx, Jy, Jz [kg m^2] */
    double gravity;             /* [m/s^2] */
    double lever_x[4];          /* tau_x = sum lever_x[i] F_i [m] (plant.py _wrench_coeffs) */
    double lever_y[4];
    double lever_z[4];          /* yaw reaction per newton [m] */
    double rotor_x[4];          /* rotor positions in the body frame (ground effect) [m] */
    double rotor_y[4];
    double thrust_max_per_motor;/* [N] */
    double motor_tau;           /* first-order motor lag [s], 0 = none */
    double k_xy;                /* linear drag, world x/y [N/(m/s)] */
    double k_z;                 /* linear drag, world z [N/(m/s)] */
    double cp_height;           /* drag centre of pressure above the CoM, body z [m] (0 = none) */
    int32_t ground_effect;      /* 0 off, 1 Cheeseman-Bennett per rotor */
    double rotor_radius;        /* R [m] */
    double ge_height_min;       /* rotor height clamp [m] */
    double ground_z;            /* height of the ground plane [m] */
    int32_t fan;                /* 0 off, 1 local wind region */
    double fan_origin[3];       /* [m], world */
    double fan_dir[3];          /* unit jet direction, world */
    double fan_speed;           /* mean wind on the axis at the fan [m/s] */
    double fan_radius;          /* Gaussian radius of the jet [m] */
    double fan_length;          /* axial decay length [m] */
    int32_t state_hold_ticks;   /* position/velocity/angles refreshed every this many ticks */
    uint32_t first_tick;        /* stabilizerStep of tick 0 (the firmware starts at 1) */
    double diverge_m;           /* stop when |p| exceeds this or the state is not finite [m] */
    /* the vehicle's non-idealities (plant.py PlantParams / SensorModel), 0 = off */
    double thrust_min_per_motor;/* motor dead zone: a command below it gives no force [N] */
    double battery_sag_per_s;   /* maximum force lost per second of flight [1/s] */
    double battery_sag_load;    /* maximum force lost at mean command 1 [-] */
    double motor_scale[4];      /* per-motor thrust factor [-] (default 1) */
    double estimate_tau;        /* first-order lag of the position/velocity estimate [s] */
    double gyro_lpf_hz;         /* two-pole Butterworth low-pass on the gyro [Hz] */
} hgdo_sim_config_t;

/** Plant state: position, velocity (world), quaternion w,x,y,z, body rate, rotor forces. */
typedef struct {
    double p[3];
    double v[3];
    double q[4];
    double w[3];
    double F[4];
} hgdo_sim_state_t;

/** Per-tick inputs, row k of arrays of n rows; any pointer may be NULL (zeros). */
typedef struct {
    const int32_t *sp_mode;     /* n: 0 null setpoint, 1 position (x/y/z/yaw modeAbs) */
    const double *sp_pos;       /* n x 3 [m] */
    const double *sp_vel;       /* n x 3 [m/s] */
    const double *sp_acc;       /* n x 3 [m/s^2] */
    const double *sp_yaw;       /* n [rad] */
    const double *force;        /* n x 3 external force, world [N] */
    const double *torque;       /* n x 3 external torque, body [N m] */
    const double *wind;         /* n x 3 ambient wind, world [m/s] */
    const double *fan_gust;     /* n x 3 fluctuation inside the fan region [m/s] */
    const double *noise_pos;    /* n x 3, used on sample ticks [m] */
    const double *noise_vel;    /* n x 3, used on sample ticks [m/s] */
    const double *noise_eta;    /* n x 3, used on sample ticks [rad] */
    const double *noise_gyro;   /* n x 3, every tick [rad/s] */
} hgdo_sim_inputs_t;

/** Records after each tick, n rows; any pointer may be NULL (not recorded). */
typedef struct {
    double *position;           /* n x 3 */
    double *velocity;           /* n x 3 */
    double *eta;                /* n x 3 ZYX Euler [rad] */
    double *omega;              /* n x 3 */
    double *motor;              /* n x 4 command sent to the motors (0..1) */
    double *thrust;             /* n applied thrust the core reports [N] */
    double *torque;             /* n x 3 applied torque the core reports [N m] */
    double *dhat1;              /* n x 3 */
    double *dhat2;              /* n x 3 */
    double *d1_true;            /* n x 3 */
    double *d2_true;            /* n x 3 */
    double *eta_cmd;            /* n x 3 */
    double *wind_total;         /* n x 3 wind the plant saw (ambient + fan) */
    double *ge_ratio;           /* n mean ground-effect thrust ratio over the rotors */
    int32_t *status;            /* n core status */
} hgdo_sim_record_t;

/** Fill a configuration with the plant.py defaults of PlantParams.paper() (no drag, no lag). */
void hgdo_sim_config_default(hgdo_sim_config_t *cfg);

/**
 * Fly n ticks through controllerOutOfTree (initialise and parameterise the adapter first).
 * state is the plant state, updated in place. Returns the number of ticks flown: n, or the
 * tick at which the plant left diverge_m or became non-finite (rows after it are untouched),
 * or -1 for a NULL pointer / bad configuration.
 */
int64_t hgdo_sim_fly(const hgdo_sim_config_t *cfg, hgdo_sim_state_t *state,
                     const hgdo_sim_inputs_t *in, hgdo_sim_record_t *rec, int64_t n);

/**
 * The plant alone, open loop: n steps with motor commands motor (n x 4, clipped to [0, 1],
 * non-finite = 0) and the force/torque/wind(/fan_gust) of in (setpoints and noise ignored).
 * Writes the state after each step into states (n x 17: p, v, q, w, F), and d1_true/d2_true
 * (n x 3 each, may be NULL). Returns n or -1.
 */
int64_t hgdo_sim_plant_run(const hgdo_sim_config_t *cfg, hgdo_sim_state_t *state,
                           const double *motor, const hgdo_sim_inputs_t *in, double *states,
                           double *d1_true, double *d2_true, int64_t n);
/* HGDO_SIM_CDEF_END */

#endif
