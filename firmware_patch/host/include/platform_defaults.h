/*
 * Host stand-in for the firmware's platform_defaults.h: the airframe macros the adapter takes
 * from the firmware, with the values the firmware uses by default for a Crazyflie 2.1 with
 * 2.1+ propellers and battery-compensated thrust (its Kconfig defaults). On the vehicle the
 * firmware's own header is used instead and follows Kconfig (legacy propellers, the thrust
 * upgrade kit's 0.18 N, a modified mass).
 */
#ifndef HGDO_HOST_PLATFORM_DEFAULTS_H
#define HGDO_HOST_PLATFORM_DEFAULTS_H

#define CONFIG_ENABLE_THRUST_BAT_COMPENSATED 1

#define ARM_LENGTH 0.046f                      /* m, centre to motor */
#define CF_MASS 0.029f                         /* kg */
#define THRUST_MIN 0.012817578393224994f       /* N per motor: below it the motor gets PWM 0 */
#define THRUST_MAX 0.12f                       /* N per motor at normalised force 1 */
#define THRUST2TORQUE 0.0069928948992470565f   /* m, yaw torque per newton of thrust */

#endif
