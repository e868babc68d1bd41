/*
 * fidelity_replay.c - replays a recorded flight through controllerOutOfTree and the motor
 * power distribution, for tests/test_firmware_fidelity.py. Built twice from the same source:
 * on the project's host declarations (firmware_patch/host/include, motors by the project's
 * reading of the firmware's power distribution below), and with HGDO_REPLAY_FIRMWARE on the
 * firmware's own headers and its power_distribution_quadrotor.c. The two outputs must match
 * bit for bit.
 *
 * Input (stdin): per tick REPLAY_COLUMNS float32 in the order of COLUMNS in the test.
 * Output (stdout): per tick controlMode (int32), the four words of the control_t union
 * (float32 bits) and the four motor commands (int32, 0..65535 before capping).
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "controller.h"
#include "stabilizer_types.h"

#define REPLAY_COLUMNS 51

#ifdef HGDO_REPLAY_FIRMWARE
#include "power_distribution.h"

static void motor_commands(const control_t *control, int32_t motors[4])
{
    motors_thrust_uncapped_t uncapped;
    memset(&uncapped, 0, sizeof uncapped);
    powerDistribution(control, &uncapped);
    for (int i = 0; i < 4; i++) {
        motors[i] = uncapped.list[i];
    }
}
#else
#include "platform_defaults.h"

/* Force mode: each force clipped to [0, 1] of full scale; force/torque mode: the X
   allocation of the wrench, negative forces to 0, as a fraction of THRUST_MAX. */
static void motor_commands(const control_t *control, int32_t motors[4])
{
    float force[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    float scale = 1.0f;
    if (control->controlMode == controlModeForce) {
        for (int i = 0; i < 4; i++) {
            float f = control->normalizedForces[i];
            force[i] = (f < 0.0f) ? 0.0f : ((f > 1.0f) ? 1.0f : f);
        }
    } else if (control->controlMode == controlModeForceTorque) {
        const float arm = 0.707106781f * ARM_LENGTH;
        float roll = 0.25f / arm * control->torqueX;
        float pitch = 0.25f / arm * control->torqueY;
        float collective = 0.25f * control->thrustSi;
        float yaw = 0.25f * control->torqueZ / THRUST2TORQUE;
        float mixed[4] = {collective - roll - pitch - yaw, collective - roll + pitch + yaw,
                          collective + roll + pitch - yaw, collective + roll - pitch + yaw};
        for (int i = 0; i < 4; i++) {
            force[i] = (mixed[i] < 0.0f) ? 0.0f : mixed[i];
        }
        scale = THRUST_MAX;
    }
    for (int i = 0; i < 4; i++) {
        float f = (control->controlMode == controlModeForceTorque) ? force[i] / scale : force[i];
        motors[i] = (int32_t)(f * (float)UINT16_MAX);
    }
}
#endif

static void fill(const float *v, state_t *state, sensorData_t *sensors, setpoint_t *sp)
{
    state->position.x = v[0];
    state->position.y = v[1];
    state->position.z = v[2];
    state->velocity.x = v[3];
    state->velocity.y = v[4];
    state->velocity.z = v[5];
    state->attitudeQuaternion.x = v[6];
    state->attitudeQuaternion.y = v[7];
    state->attitudeQuaternion.z = v[8];
    state->attitudeQuaternion.w = v[9];
    state->acc.x = v[10];
    state->acc.y = v[11];
    state->acc.z = v[12];
    sensors->gyro.x = v[13];
    sensors->gyro.y = v[14];
    sensors->gyro.z = v[15];
    sensors->acc.x = v[16];
    sensors->acc.y = v[17];
    sensors->acc.z = v[18];
    sp->mode.x = (stab_mode_t)(int)v[19];
    sp->mode.y = (stab_mode_t)(int)v[20];
    sp->mode.z = (stab_mode_t)(int)v[21];
    sp->mode.roll = (stab_mode_t)(int)v[22];
    sp->mode.pitch = (stab_mode_t)(int)v[23];
    sp->mode.yaw = (stab_mode_t)(int)v[24];
    sp->mode.quat = (stab_mode_t)(int)v[25];
    sp->velocity_body = v[26] != 0.0f;
    sp->position.x = v[27];
    sp->position.y = v[28];
    sp->position.z = v[29];
    sp->velocity.x = v[30];
    sp->velocity.y = v[31];
    sp->velocity.z = v[32];
    sp->acceleration.x = v[33];
    sp->acceleration.y = v[34];
    sp->acceleration.z = v[35];
    sp->attitude.roll = v[36];
    sp->attitude.pitch = v[37];
    sp->attitude.yaw = v[38];
    sp->attitudeRate.roll = v[39];
    sp->attitudeRate.pitch = v[40];
    sp->attitudeRate.yaw = v[41];
    sp->attitudeQuaternion.x = v[42];
    sp->attitudeQuaternion.y = v[43];
    sp->attitudeQuaternion.z = v[44];
    sp->attitudeQuaternion.w = v[45];
    sp->thrust = v[46];
    /* v[47] is the tick; the estimator's angles (what the adapter flies) after it */
    state->attitude.roll = v[48];
    state->attitude.pitch = v[49];
    state->attitude.yaw = v[50];
}

int main(void)
{
    static state_t state;
    static sensorData_t sensors;
    static setpoint_t setpoint;
    static control_t control;
    float row[REPLAY_COLUMNS];
    controllerOutOfTreeInit();
    while (fread(row, sizeof row, 1, stdin) == 1) {
        fill(row, &state, &sensors, &setpoint);
        controllerOutOfTree(&control, &setpoint, &sensors, &state, (stabilizerStep_t)row[47]);
        int32_t record[9];
        int32_t mode = (int32_t)control.controlMode;
        record[0] = mode;
        memcpy(&record[1], &control.normalizedForces[0], 4 * sizeof(float));
        motor_commands(&control, &record[5]);
        if (fwrite(record, sizeof record, 1, stdout) != 1) {
            return 1;
        }
    }
    return 0;
}
