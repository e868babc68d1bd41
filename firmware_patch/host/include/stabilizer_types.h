/*
 * Host stand-in for the Crazyflie firmware's stabilizer_types.h (tag 2026.08): the types the
 * hgdo adapter touches, declared by this project so the adapter builds and runs on a PC.
 *
 * Field order and types mirror the firmware's structs so the same adapter source compiles
 * against either header. The host ABI applies: enums are 4 bytes on x86-64 (1 byte on the
 * Cortex-M4), so setpoint_t is 152 bytes here and 128 on the vehicle; nothing may depend on
 * the target layout. Units are the firmware's (degrees, deg/s, g, the legacy pitch sign).
 */
#ifndef HGDO_HOST_STABILIZER_TYPES_H
#define HGDO_HOST_STABILIZER_TYPES_H

#include <stdbool.h>
#include <stdint.h>

/* HGDO_FW_CDEF_BEGIN */
typedef uint32_t stabilizerStep_t;

typedef union {
    struct {
        float x;
        float y;
        float z;
    };
    float axis[3];
} Axis3f;

typedef struct attitude_s {
    uint32_t timestamp;
    float roll;   /* deg */
    float pitch;  /* deg, legacy sign: positive = nose up */
    float yaw;    /* deg */
} attitude_t;

struct vec3_s {
    uint32_t timestamp;
    float x;
    float y;
    float z;
};
typedef struct vec3_s vector_t;
typedef struct vec3_s point_t;
typedef struct vec3_s velocity_t;
typedef struct vec3_s acc_t;
typedef struct vec3_s jerk_t;

typedef struct quaternion_s {
    union {
        struct {
            float q0;
            float q1;
            float q2;
            float q3;
        };
        struct {
            float x;
            float y;
            float z;
            float w;
        };
    };
} quaternion_t;

typedef struct baro_s {
    float pressure;     /* mbar */
    float temperature;  /* deg C */
    float asl;          /* m */
} baro_t;

typedef struct sensorData_s {
    Axis3f acc;                   /* g, body frame, gravity included */
    Axis3f gyro;                  /* deg/s, body frame */
    Axis3f mag;                   /* gauss */
    baro_t baro;
    uint64_t interruptTimestamp;
} sensorData_t;

typedef struct state_s {
    attitude_t attitude;          /* deg, legacy pitch sign */
    quaternion_t attitudeQuaternion;
    point_t position;             /* m, world */
    velocity_t velocity;          /* m/s, world */
    acc_t acc;                    /* g, world, gravity removed from z */
} state_t;

typedef enum mode_e {
    modeDisable = 0,
    modeAbs = 1,
    modeVelocity = 2
} stab_mode_t;

typedef struct setpoint_mode_s {
    stab_mode_t x;
    stab_mode_t y;
    stab_mode_t z;
    stab_mode_t roll;
    stab_mode_t pitch;
    stab_mode_t yaw;
    stab_mode_t quat;
} setpoint_mode_t;

typedef struct setpoint_s {
    uint32_t timestamp;
    attitude_t attitude;          /* deg */
    attitude_t attitudeRate;      /* deg/s */
    quaternion_t attitudeQuaternion;
    float thrust;                 /* legacy 0..65535 scale */
    point_t position;             /* m */
    velocity_t velocity;          /* m/s */
    acc_t acceleration;           /* m/s^2 */
    jerk_t jerk;                  /* m/s^3 */
    bool velocity_body;           /* velocity given in the body-yaw frame */
    setpoint_mode_t mode;
} setpoint_t;

typedef enum control_mode_e {
    controlModeLegacy = 0,
    controlModeForceTorque = 1,
    controlModeForce = 2
} control_mode_t;

typedef struct control_s {
    union {
        struct {
            int16_t roll;
            int16_t pitch;
            int16_t yaw;
            float thrust;
        };
        struct {
            float thrustSi;       /* N */
            union {
                float torque[3];  /* N m */
                struct {
                    float torqueX;
                    float torqueY;
                    float torqueZ;
                };
            };
        };
        float normalizedForces[4]; /* 0..1 per motor, M1..M4 */
    };
    control_mode_t controlMode;
} control_t;
/* HGDO_FW_CDEF_END */

#define RATE_1000_HZ 1000
#define RATE_500_HZ 500
#define RATE_250_HZ 250
#define RATE_100_HZ 100
#define RATE_MAIN_LOOP RATE_1000_HZ
#define ATTITUDE_RATE RATE_500_HZ
#define POSITION_RATE RATE_100_HZ
#define RATE_DO_EXECUTE(RATE_HZ, TICK) (((TICK) % (RATE_MAIN_LOOP / (RATE_HZ))) == 0)

#endif
